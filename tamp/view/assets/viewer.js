/* The plan viewer of reorient-tamp: draws the scene written into the page by
 * tamp/view/page.py (JSON in <script id="scene-data">) with three.js (the global THREE of
 * three.bundle.min.js). Units: metres, seconds; the world's z axis points up.
 *
 * URL parameters: key=N (show key pose N, 0-based over the whole plan), t=SECONDS,
 * layers=visual,collision,... (the layers shown), ui=0 (no panels), play=1 (start playing).
 * window.viewer exposes the state for scripts: bodies (names), keyposes, setTime(t),
 * gotoKey(i), setLayer(name, on), camera, ready (true once a frame is drawn) and frames (how
 * many were drawn; the page draws only when the time, the layers or the camera change).
 */
(function () {
  "use strict";

  function decode(b64, Type) {
    const bin = atob(b64);
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return new Type(bytes.buffer);
  }

  const data = JSON.parse(document.getElementById("scene-data").textContent);
  const params = new URLSearchParams(window.location.search);
  const times = decode(data.times, Float32Array);
  const nSamples = times.length;
  const tracks = decode(data.tracks, Float32Array); // (k, s, 7): x y z qx qy qz qw
  const tEnd = times[nSamples - 1];

  // --- renderer, camera, lights ------------------------------------------------------------
  const canvasHost = document.getElementById("view");
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.outputColorSpace = THREE.SRGBColorSpace;
  canvasHost.appendChild(renderer.domElement);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xf4f5f7);
  const cam = data.camera;
  const camera = new THREE.PerspectiveCamera(cam.fov_deg, 1, 0.01, 50);
  camera.up.set(0, 0, 1);
  camera.position.set(cam.position[0], cam.position[1], cam.position[2]);
  const controls = new THREE.OrbitControls(camera, renderer.domElement);
  controls.target.set(cam.target[0], cam.target[1], cam.target[2]);
  controls.update();
  let dirty = true; // draw only when something changed
  controls.addEventListener("change", function () {
    dirty = true;
  });
  scene.add(new THREE.HemisphereLight(0xffffff, 0x8a8a80, 1.6));
  const sun = new THREE.DirectionalLight(0xffffff, 1.6);
  sun.position.set(2, -1.5, 3);
  scene.add(sun);
  const fill = new THREE.DirectionalLight(0xffffff, 0.6);
  fill.position.set(-2, 2, 1);
  scene.add(fill);

  if (data.table_z !== null) {
    const cells = Math.max(1, Math.round(data.grid_size / 0.1));
    const grid = new THREE.GridHelper(cells * 0.1, cells, 0xa8a8a0, 0xbdbdb5); // 10 cm cells
    grid.rotation.x = Math.PI / 2;
    grid.position.set(data.grid_center[0], data.grid_center[1], data.table_z + 0.0005);
    scene.add(grid);
  }

  // --- layers --------------------------------------------------------------------------------
  const layerOn = {};
  const defaults = new Set(data.layers_on);
  const chosen = params.get("layers");
  const on = chosen === null ? defaults : new Set(chosen.split(",").filter((s) => s));
  for (const name of data.layers) layerOn[name] = on.has(name);
  layerOn.world = true;

  // --- meshes and bodies -------------------------------------------------------------------
  const geometries = data.meshes.map(function (m) {
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(decode(m.positions, Float32Array), 3));
    g.setIndex(new THREE.BufferAttribute(decode(m.indices, Uint32Array), 1));
    g.computeVertexNormals();
    return g;
  });
  const bodies = data.bodies.map(function (b) {
    const flat = b.kind === "object" || b.kind === "ghost" || b.kind === "obstacle";
    const mat = new THREE.MeshStandardMaterial({
      color: new THREE.Color(b.color),
      roughness: 0.75,
      metalness: 0.0,
      flatShading: flat,
      transparent: b.opacity < 1,
      opacity: b.opacity,
      depthWrite: b.opacity >= 1,
      side: THREE.DoubleSide,
      polygonOffset: b.layer === "collision",
      polygonOffsetFactor: -2,
      polygonOffsetUnits: -2,
    });
    const mesh = new THREE.Mesh(geometries[b.mesh], mat);
    mesh.matrixAutoUpdate = false;
    const T = new THREE.Matrix4().fromArray(b.T).transpose(); // row-major in the file
    if (b.kind === "object" || b.kind === "ghost") {
      const edges = new THREE.LineSegments(
        new THREE.EdgesGeometry(geometries[b.mesh], 30),
        new THREE.LineBasicMaterial({ color: 0x222222, transparent: b.opacity < 1, opacity: Math.min(1, b.opacity * 2.5) })
      );
      mesh.add(edges);
    }
    scene.add(mesh);
    return { spec: b, mesh: mesh, T: T };
  });
  const lines = data.lines.map(function (l) {
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(decode(l.segments, Float32Array), 3));
    const seg = new THREE.LineSegments(g, new THREE.LineBasicMaterial({ color: new THREE.Color(l.color) }));
    scene.add(seg);
    return { spec: l, obj: seg };
  });
  const labelHost = document.getElementById("labels");
  const labels = data.labels.map(function (l) {
    const div = document.createElement("div");
    div.className = "label";
    div.textContent = l.text;
    labelHost.appendChild(div);
    return { spec: l, div: div, p: new THREE.Vector3(l.position[0], l.position[1], l.position[2]) };
  });

  // --- time ----------------------------------------------------------------------------------
  let t = 0;
  let playing = params.get("play") === "1";
  let speed = 1;
  const tmpA = new THREE.Quaternion();
  const tmpB = new THREE.Quaternion();
  const pa = new THREE.Vector3();
  const pb = new THREE.Vector3();
  const one = new THREE.Vector3(1, 1, 1);
  const M = new THREE.Matrix4();

  function sampleAt(time) {
    let lo = 0;
    let hi = nSamples - 1;
    if (time <= times[0]) return [0, 0];
    if (time >= times[hi]) return [hi, 0];
    while (hi - lo > 1) {
      const mid = (lo + hi) >> 1;
      if (times[mid] <= time) lo = mid;
      else hi = mid;
    }
    const dt = times[lo + 1] - times[lo];
    return [lo, dt > 0 ? (time - times[lo]) / dt : 0];
  }

  function trackMatrix(k, s, f, out) {
    const i = (k * nSamples + s) * 7;
    pa.set(tracks[i], tracks[i + 1], tracks[i + 2]);
    tmpA.set(tracks[i + 3], tracks[i + 4], tracks[i + 5], tracks[i + 6]);
    if (f > 0 && s + 1 < nSamples) {
      const j = i + 7;
      pb.set(tracks[j], tracks[j + 1], tracks[j + 2]);
      tmpB.set(tracks[j + 3], tracks[j + 4], tracks[j + 5], tracks[j + 6]);
      pa.lerp(pb, f);
      tmpA.slerp(tmpB, f);
    }
    return out.compose(pa, tmpA, one);
  }

  function inWindow(w, s) {
    return w === null || (s >= w[0] && s <= w[1]);
  }

  function update() {
    const sf = sampleAt(t);
    const s = sf[0];
    const f = sf[1];
    for (const b of bodies) {
      const spec = b.spec;
      b.mesh.visible = layerOn[spec.layer] && inWindow(spec.window, s);
      if (!b.mesh.visible) continue;
      if (spec.track < 0) b.mesh.matrix.copy(b.T);
      else b.mesh.matrix.multiplyMatrices(trackMatrix(spec.track, s, f, M), b.T);
      b.mesh.matrixWorldNeedsUpdate = true;
    }
    for (const l of lines) l.obj.visible = layerOn[l.spec.layer] && inWindow(l.spec.window, s);
    for (const l of labels) l.visible = layerOn[l.spec.layer] && inWindow(l.spec.window, s);
    updatePanel(s);
    dirty = true;
  }

  // --- panel ---------------------------------------------------------------------------------
  const slider = document.getElementById("time");
  const clock = document.getElementById("clock");
  const keyInfo = document.getElementById("keyinfo");
  const keySelect = document.getElementById("keys");
  const playButton = document.getElementById("play");
  slider.max = String(tEnd);
  slider.step = "0.001";
  data.keyposes.forEach(function (k, i) {
    const opt = document.createElement("option");
    opt.value = String(i);
    const action = data.actions[k.action][0];
    opt.textContent = (i + 1) + ". " + k.label + "  [" + action + "]";
    keySelect.appendChild(opt);
  });
  const toggles = document.getElementById("toggles");
  for (const name of data.layers) {
    if (name === "world") continue;
    const lab = document.createElement("label");
    const box = document.createElement("input");
    box.type = "checkbox";
    box.checked = layerOn[name];
    box.id = "layer-" + name;
    box.addEventListener("change", function () {
      layerOn[name] = box.checked;
      update();
    });
    lab.appendChild(box);
    lab.appendChild(document.createTextNode(" " + data.layer_titles[name]));
    toggles.appendChild(lab);
  }

  function currentKey(s) {
    let best = -1;
    for (let i = 0; i < data.keyposes.length; i++) if (data.keyposes[i].sample <= s) best = i;
    return best;
  }

  function updatePanel(s) {
    slider.value = String(t);
    clock.textContent = t.toFixed(2) + " / " + tEnd.toFixed(2) + " s";
    const i = currentKey(s);
    if (i < 0) {
      keyInfo.textContent = "";
      return;
    }
    const k = data.keyposes[i];
    const a = data.actions[k.action];
    const exact = k.sample === s && Math.abs(times[s] - t) < 1e-4;
    keyInfo.textContent =
      (exact ? "at " : "after ") + "key pose " + (i + 1) + "/" + data.keyposes.length +
      " (" + k.kind + ", node " + k.node + "): " + k.label + " | action " + (k.action + 1) + ": " + a[0];
    if (exact) keySelect.value = String(i);
  }

  function setTime(time) {
    t = Math.min(Math.max(time, 0), tEnd);
    update();
  }
  function gotoKey(i) {
    const k = data.keyposes[Math.min(Math.max(i, 0), data.keyposes.length - 1)];
    playing = false;
    playButton.textContent = "play";
    setTime(times[k.sample]);
  }
  slider.addEventListener("input", function () {
    setTime(parseFloat(slider.value));
  });
  keySelect.addEventListener("change", function () {
    gotoKey(parseInt(keySelect.value, 10));
  });
  document.getElementById("prev").addEventListener("click", function () {
    const i = currentKey(sampleAt(t - 1e-3)[0]);
    gotoKey(i - (Math.abs(times[data.keyposes[Math.max(i, 0)].sample] - t) < 1e-4 ? 1 : 0));
  });
  document.getElementById("next").addEventListener("click", function () {
    for (let i = 0; i < data.keyposes.length; i++)
      if (times[data.keyposes[i].sample] > t + 1e-4) return gotoKey(i);
  });
  playButton.addEventListener("click", function () {
    playing = !playing;
    if (playing && t >= tEnd) t = 0;
    playButton.textContent = playing ? "pause" : "play";
  });
  document.getElementById("speed").addEventListener("change", function (e) {
    speed = parseFloat(e.target.value);
  });
  if (params.get("ui") === "0") document.body.classList.add("bare");

  // --- drawing -------------------------------------------------------------------------------
  function resize() {
    const w = canvasHost.clientWidth;
    const h = canvasHost.clientHeight;
    renderer.setSize(w, h, false);
    camera.aspect = w / Math.max(h, 1);
    camera.updateProjectionMatrix();
    dirty = true;
  }
  window.addEventListener("resize", resize);
  const v = new THREE.Vector3();
  function placeLabels() {
    const w = canvasHost.clientWidth;
    const h = canvasHost.clientHeight;
    for (const l of labels) {
      if (!l.visible) {
        l.div.style.display = "none";
        continue;
      }
      v.copy(l.p).project(camera);
      l.div.style.display = v.z < 1 ? "block" : "none";
      l.div.style.left = ((v.x + 1) / 2) * w + "px";
      l.div.style.top = ((1 - v.y) / 2) * h + "px";
    }
  }
  let last = performance.now();
  let frames = 0;
  function frame(now) {
    const dt = (now - last) / 1000;
    last = now;
    if (playing) {
      t += dt * speed;
      if (t >= tEnd) {
        t = tEnd;
        playing = false;
        playButton.textContent = "play";
      }
      update();
    }
    controls.update();
    if (dirty) {
      dirty = false;
      renderer.render(scene, camera);
      placeLabels();
      frames++;
      window.viewer.frames = frames;
      if (frames === 1) {
        window.viewer.ready = true;
        document.body.dataset.ready = "1";
      }
    }
    requestAnimationFrame(frame);
  }

  window.viewer = {
    bodies: data.bodies.map((b) => b.name),
    keyposes: data.keyposes,
    times: times,
    camera: camera,
    ready: false,
    setTime: setTime,
    gotoKey: gotoKey,
    setLayer: function (name, value) {
      layerOn[name] = !!value;
      const box = document.getElementById("layer-" + name);
      if (box) box.checked = !!value;
      update();
    },
    time: function () {
      return t;
    },
  };
  document.body.dataset.bodies = JSON.stringify(window.viewer.bodies);

  resize();
  if (params.has("key")) gotoKey(parseInt(params.get("key"), 10));
  else if (params.has("t")) setTime(parseFloat(params.get("t")));
  else setTime(0);
  if (playing) playButton.textContent = "pause";
  requestAnimationFrame(frame);
})();
