/* The report's 3D view: the prior and the refined scene (glTF binary, gzipped and inlined as base64
 * in <script type="application/octet-stream" id="glb-prior|glb-refined">) parsed by three.js's
 * GLTFLoader, shown with OrbitControls, a hemisphere light, a sun with shadows and a ground disc;
 * the camera framed on the plants, kept when the scene is switched. It renders on demand (on a
 * camera change, a resize, a switch) and reports its state in #viewer's data-state: loading,
 * prior, refined or error. Needs the global GreenscapesViewer of viewer.bundle.js (three.js,
 * vendored by scripts/vendor_viewer.sh). */
(function () {
  "use strict";
  var root = document.getElementById("viewer");
  if (!root) return;
  var status = root.querySelector(".viewer-status");
  var canvas = root.querySelector("canvas");
  var buttons = Array.prototype.slice.call(root.querySelectorAll("button[data-scene]"));
  status.textContent = "loading the scenes…";

  function fail(message) {
    root.dataset.state = "error";
    status.textContent = message;
    console.error("greenscapes viewer: " + message);
  }

  var V = window.GreenscapesViewer;
  if (!V) return fail("the viewer script is missing from this page");
  if (typeof DecompressionStream === "undefined") {
    return fail("this browser cannot unpack the scenes (it needs DecompressionStream: " +
                "Chrome 80, Firefox 113, Safari 16.4 or later)");
  }
  var THREE = V.THREE;

  function decode(id) {
    var text = atob(document.getElementById(id).textContent.replace(/\s+/g, ""));
    var bytes = new Uint8Array(text.length);
    for (var i = 0; i < text.length; i++) bytes[i] = text.charCodeAt(i);
    var unpacked = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("gzip"));
    return new Response(unpacked).arrayBuffer();
  }

  function parse(buffer) {
    return new Promise(function (resolve, reject) {
      new V.GLTFLoader().parse(buffer, "", function (gltf) { resolve(gltf.scene); }, reject);
    });
  }

  var renderer;
  try {
    renderer = new THREE.WebGLRenderer({ canvas: canvas, antialias: true });
  } catch (error) {
    return fail("WebGL is not available in this browser (" + error.message + ")");
  }
  renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
  renderer.shadowMap.enabled = true;
  renderer.shadowMap.type = THREE.PCFShadowMap;

  var scene = new THREE.Scene();
  scene.background = new THREE.Color(0xdce8f2);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x7a7660, 1.4));
  var sun = new THREE.DirectionalLight(0xfff6e8, 2.0);
  sun.castShadow = true;
  sun.shadow.mapSize.set(2048, 2048);
  scene.add(sun, sun.target);
  var camera = new THREE.PerspectiveCamera(40, 1, 0.5, 5000);
  var controls = new V.OrbitControls(camera, canvas);
  controls.maxPolarAngle = Math.PI / 2 - 0.03;  // the camera stays above the ground
  controls.screenSpacePanning = false;

  // The near plane follows the camera's distance to its target: depth precision at every zoom.
  function render() {
    camera.near = Math.max(0.05, 0.05 * camera.position.distanceTo(controls.target));
    camera.updateProjectionMatrix();
    renderer.render(scene, camera);
  }

  function resize() {
    var width = canvas.clientWidth, height = canvas.clientHeight;
    if (!width || !height) return;
    renderer.setSize(width, height, false);
    camera.aspect = width / height;
    render();
  }

  // The camera looks at the plants (the nodes named plant_*; the whole scene if there are none)
  // from the south-south-east, about 40° above the horizon (glTF: x east, y up, z south); the
  // sun's shadow camera and the ground disc cover the whole scene. Returns the disc.
  function frame(model) {
    var box = new THREE.Box3().setFromObject(model);
    var plants = new THREE.Box3();
    model.traverse(function (o) { if (/^plant_/.test(o.name)) plants.expandByObject(o); });
    var sphere = (plants.isEmpty() ? box : plants).getBoundingSphere(new THREE.Sphere());
    var r = Math.max(sphere.radius, 1);
    var R = Math.max(box.getBoundingSphere(new THREE.Sphere()).radius, r);
    var centre = new THREE.Vector3(sphere.center.x, box.min.y, sphere.center.z);
    var distance = 0.8 * r / Math.tan(THREE.MathUtils.degToRad(camera.fov / 2));
    var view = new THREE.Vector3(0.3, 0.75, 0.9).normalize().multiplyScalar(distance);
    camera.position.copy(centre).add(view);
    camera.far = 20 * (distance + R);
    controls.target.copy(centre);
    controls.maxDistance = 4 * (distance + R);
    controls.update();
    sun.position.copy(centre).add(new THREE.Vector3(-0.45, 1.0, 0.55).normalize().multiplyScalar(2 * R));
    sun.target.position.copy(centre);
    var s = sun.shadow.camera;
    s.left = s.bottom = -R;
    s.right = s.top = R;
    s.near = 0.1 * R;
    s.far = 4 * R;
    s.updateProjectionMatrix();
    sun.shadow.bias = -0.0004;
    sun.shadow.normalBias = 4 * R / sun.shadow.mapSize.x;
    scene.fog = new THREE.Fog(0xdce8f2, 3 * (distance + R), 8 * (distance + R));
    var disc = new THREE.Mesh(new THREE.CircleGeometry(8 * R, 96),
                              new THREE.MeshLambertMaterial({ color: 0xd3d9c9 }));
    disc.rotation.x = -Math.PI / 2;
    disc.position.set(centre.x, box.min.y, centre.z);
    scene.add(disc);
    return disc;
  }

  // The ground classes lie 3 mm apart, in painting order (export/gltf.py): closer than the depth
  // test tells apart across the context's few large triangles (seen: whole lawns lost under the
  // context from 250 m in Chromium's software renderer). Nothing lies below the ground and the
  // camera stays above it, so the layers (the disc first, then lowest first) are painted instead:
  // drawn before everything else, without depth test or write; every other mesh is then drawn
  // over them with its own depth test.
  function paintGround(layers) {
    layers.forEach(function (o) { o.geometry.computeBoundingBox(); });
    layers.sort(function (a, b) {
      return a.userData.first ? -1 : b.userData.first ? 1 :
        a.geometry.boundingBox.min.y - b.geometry.boundingBox.min.y;
    });
    layers.forEach(function (o, rank) {
      o.material = o.material.clone();
      o.material.depthTest = false;
      o.material.depthWrite = false;
      o.renderOrder = rank - layers.length;
      o.castShadow = false;
      o.receiveShadow = true;
    });
  }

  var models = {};
  var current = null;
  function show(name) {
    if (current) scene.remove(current);
    current = models[name];
    scene.add(current);
    buttons.forEach(function (b) { b.setAttribute("aria-pressed", String(b.dataset.scene === name)); });
    render();
    root.dataset.state = name;
    status.textContent = name + " layout";
  }

  var names = ["refined", "prior"].filter(function (n) { return document.getElementById("glb-" + n); });
  if (!names.length) return fail("no scene is embedded in this page");
  Promise.all(names.map(function (n) { return decode("glb-" + n).then(parse); })).then(function (scenes) {
    var disc = frame(scenes[0]);
    disc.userData.first = true;
    var layers = [disc];
    scenes.forEach(function (model, i) {
      model.traverse(function (o) {
        if (!o.isMesh) return;
        o.castShadow = o.receiveShadow = true;
        if (/^ground_/.test(o.name)) layers.push(o);
      });
      models[names[i]] = model;
    });
    paintGround(layers);
    buttons.forEach(function (b) {
      b.disabled = !models[b.dataset.scene];
      b.addEventListener("click", function () { show(b.dataset.scene); });
    });
    controls.addEventListener("change", render);
    new ResizeObserver(resize).observe(canvas);
    resize();
    show(names[0]);
  }).catch(function (error) {
    fail("the scene could not be read (" + (error && error.message ? error.message : error) + ")");
  });
})();
