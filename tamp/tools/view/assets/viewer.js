/* The plan viewer of reorient-tamp: draws the scene written into the page by
 * tamp/tools/view/page.py (JSON in <script id="scene-data">) with three.js (the global THREE of
 * three.bundle.min.js). Units: metres, seconds; the world's z axis points up.
 *
 * URL parameters: key=N (show key pose N, counted from 1 over the whole plan, as the label
 * "key pose N/36" counts), t=SECONDS, layers=visual,collision,... (the layers shown), ui=0
 * (no panels), play=1 (start playing), follow=0 (key poses keep the camera where it is).
 *
 * Camera: the page opens on the whole scene (every body shown and what the plan's motion
 * spans, data.camera.bounds), seen from data.camera's direction and fitted to the canvas; at
 * a key pose it frames the object the action moves and the hand (unless "follow" is off),
 * seen from the key pose's view direction (across the jaw, the arm behind the hand: see
 * tamp/tools/view/scene.py, key_view_direction). "whole scene" frames everything again, from the
 * direction the camera has.
 *
 * window.viewer exposes the state for scripts: bodies (names), keyposes, setTime(t),
 * gotoKey(i) (i counted from 0, the keyposes array's index), setLayer(name, on), camera,
 * frameScene(), frameKey(i), projection() (the camera's matrices and the canvas size, to
 * project points as the page does), ready (true once a frame is drawn) and frames (how many
 * were drawn; the page draws only when the time, the layers or the camera change).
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
  let refit = null; // the last framing, redone when the canvas changes size (until the user orbits)
  controls.addEventListener("start", function () {
    refit = null;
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

  // --- framing -------------------------------------------------------------------------------
  // free fraction of the canvas's half-width and half-height around what is framed: a little
  // for the whole scene, more at a key pose (what is around the hand shows too)
  const SCENE_MARGIN = 0.08;
  const KEY_MARGIN = 0.25;
  const MIN_HALF_SCENE = 0.2; // m: the smallest half-extent the whole-scene view frames
  const MIN_HALF_KEY = 0.12; // m: the smallest half-extent a key pose's view frames
  const zUp = new THREE.Vector3(0, 0, 1);
  const boxes = geometries.map(function (g) {
    g.computeBoundingBox();
    const lo = g.boundingBox.min;
    const hi = g.boundingBox.max;
    const corners = [];
    for (let c = 0; c < 8; c++)
      corners.push(new THREE.Vector3(c & 1 ? hi.x : lo.x, c & 2 ? hi.y : lo.y, c & 4 ? hi.z : lo.z));
    return corners;
  });
  const bodyM = new THREE.Matrix4();

  function bodyCorners(b, s, f, out) {
    // the 8 world corners of body b's mesh box at sample s (+ fraction f)
    if (b.spec.track < 0) bodyM.copy(b.T);
    else bodyM.multiplyMatrices(trackMatrix(b.spec.track, s, f, M), b.T);
    for (const c of boxes[b.spec.mesh]) out.push(c.clone().applyMatrix4(bodyM));
  }

  function fitView(points, minHalf, margin, view) {
    // look along view (towards the camera; default: the current direction), aim at the
    // points' extent and stand back until every point is inside the canvas but for
    // margin (a pinhole camera: |x| / depth <= tan of the half field of view)
    if (points.length === 0) return;
    const dir = view ? new THREE.Vector3(view[0], view[1], view[2]).normalize()
      : new THREE.Vector3().subVectors(camera.position, controls.target).normalize();
    const fwd = dir.clone().negate();
    const right = new THREE.Vector3().crossVectors(fwd, Math.abs(fwd.z) > 0.999 ? new THREE.Vector3(0, 1, 0) : zUp).normalize();
    const up = new THREE.Vector3().crossVectors(right, fwd);
    const tanV = Math.tan((camera.fov * Math.PI) / 360) * (1 - margin);
    const tanH = Math.tan((camera.fov * Math.PI) / 360) * camera.aspect * (1 - margin);
    const lo = points[0].clone();
    const hi = points[0].clone();
    for (const p of points) {
      lo.min(p);
      hi.max(p);
    }
    const look = new THREE.Vector3().addVectors(lo, hi).multiplyScalar(0.5);
    const pts = points.slice();
    const half = new THREE.Vector3().subVectors(hi, lo).multiplyScalar(0.5);
    const pad = new THREE.Vector3(Math.max(minHalf - half.x, 0), Math.max(minHalf - half.y, 0), Math.max(minHalf - half.z, 0));
    pts.push(look.clone().sub(pad), look.clone().add(pad));
    const d = new THREE.Vector3();
    function distance() {
      let dist = 0;
      for (const p of pts) {
        d.subVectors(p, look);
        const z = d.dot(fwd);
        dist = Math.max(dist, Math.abs(d.dot(right)) / tanH - z, Math.abs(d.dot(up)) / tanV - z);
      }
      return dist;
    }
    for (let it = 0; it < 3; it++) {
      // centre the picture on the points' extent
      const dist = distance();
      let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity, depth = 0;
      for (const p of pts) {
        d.subVectors(p, look);
        const z = d.dot(fwd) + dist;
        const x = d.dot(right) / (z * tanH);
        const y = d.dot(up) / (z * tanV);
        x0 = Math.min(x0, x); x1 = Math.max(x1, x);
        y0 = Math.min(y0, y); y1 = Math.max(y1, y);
        depth += z / pts.length;
      }
      look.addScaledVector(right, ((x0 + x1) / 2) * tanH * depth);
      look.addScaledVector(up, ((y0 + y1) / 2) * tanV * depth);
    }
    const dist = distance();
    controls.target.copy(look);
    camera.position.copy(look).addScaledVector(dir, dist);
    camera.far = Math.max(50, 4 * dist);
    camera.updateProjectionMatrix();
    controls.update();
    dirty = true;
  }

  function frameScene() {
    // everything shown now, and what the plan spans over time
    const sf = sampleAt(t);
    const pts = [];
    for (const b of bodies) if (layerOn[b.spec.layer] && inWindow(b.spec.window, sf[0])) bodyCorners(b, sf[0], sf[1], pts);
    const bb = data.camera.bounds;
    if (bb) for (let c = 0; c < 8; c++) pts.push(new THREE.Vector3(bb[c & 1][0], bb[(c >> 1) & 1][1], bb[(c >> 2) & 1][2]));
    fitView(pts, MIN_HALF_SCENE, SCENE_MARGIN);
    refit = frameScene;
  }

  function frameKey(i) {
    // the object the key pose's action moves, and the hand (shown or not; of several arms,
    // the hand of the key pose's arm, whose bodies are named "ARM/...")
    const k = data.keyposes[i];
    const s = k.sample;
    const pts = [];
    for (const b of bodies) {
      const hand =
        b.spec.kind === "hand" &&
        (b.spec.layer === "visual" || !layerOn.visual) &&
        (!k.arm || b.spec.name.startsWith(k.arm + "/"));
      if (hand || b.spec.name === "object/" + k.object) bodyCorners(b, s, 0, pts);
    }
    fitView(pts, MIN_HALF_KEY, KEY_MARGIN, k.view);
    refit = function () {
      frameKey(i);
    };
  }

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
  const notice = document.getElementById("notice");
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
  const followBox = document.getElementById("follow");
  followBox.checked = params.get("follow") !== "0";
  function gotoKey(i) {
    if (data.keyposes.length === 0) return;
    const j = Math.min(Math.max(i, 0), data.keyposes.length - 1);
    playing = false;
    playButton.textContent = "play";
    setTime(times[data.keyposes[j].sample]);
    if (followBox.checked) frameKey(j);
  }
  document.getElementById("whole").addEventListener("click", frameScene);
  followBox.addEventListener("change", function () {
    const i = currentKey(sampleAt(t)[0]);
    if (followBox.checked && i >= 0 && data.keyposes[i].sample === sampleAt(t)[0]) frameKey(i);
  });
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
    if (refit) refit();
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
    frameScene: frameScene,
    frameKey: frameKey,
    projection: function () {
      // column-major 4x4 arrays (three.js order) and the canvas's size in CSS pixels
      camera.updateMatrixWorld();
      return {
        projection: Array.from(camera.projectionMatrix.elements),
        view: Array.from(camera.matrixWorldInverse.elements),
        width: canvasHost.clientWidth,
        height: canvasHost.clientHeight,
      };
    },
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
  const n = data.keyposes.length;
  const key = params.has("key") ? Number(params.get("key")) : null;
  if (key !== null && n > 0) {
    // counted from 1, as the label "key pose N/n"
    if (!(Number.isInteger(key) && key >= 1 && key <= n)) {
      notice.textContent = "?key=" + params.get("key") + ": the key poses are numbered 1 to " + n + "; showing " + (key > n ? n : 1);
    }
    setTime(0);
    frameScene();
    gotoKey(Number.isFinite(key) ? Math.round(key) - 1 : 0);
  } else {
    setTime(params.has("t") ? parseFloat(params.get("t")) : 0);
    frameScene();
  }
  if (playing) playButton.textContent = "pause";
  requestAnimationFrame(frame);
})();
