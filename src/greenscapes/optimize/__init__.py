"""Refinement: the objective, the encoding of a scene as a search vector, CMA-ES."""
