/* mobman's 3D view of a run (the report's first section, and `mobman view`).
 *
 * Reads the scene that mobman.viz.scene wrote into the JSON script element #mobman-scene
 * (bodies, their visuals, every body's world pose per frame, the paths),
 * draws it with three.js (the bundle defines window.THREE) in the element #viewer, and
 * links its timeline with the report's 2D plots (figures carrying data-time-axes): moving
 * the pointer over a plot moves the robot, and the plots' cursors follow the robot's time.
 *
 * window.mobman.viewer: ready (a Promise resolved once the scene is drawn), setTime(s),
 * time(), play(), pause(), stats() -> {meshes, triangles, frames, kind}, setSize(w, h),
 * samples() (the run's samples the view holds) and live (true while it follows a run).
 *
 * Live (`mobman run --view`: the scene carries live = {events, t_final}): the scene is the
 * run's start; the samples arrive as Server-Sent Events from live.events (event "samples":
 * {i0, n, t, poses, ee, base}), are appended to the timeline and the trails, and the robot
 * shows the latest while the run computes (until the scrubber is moved back; back at the end,
 * it follows again). Event "done": the page reloads (the server then serves the run's report).
 */
(function () {
  "use strict";
  var mobman = (window.mobman = window.mobman || {});
  var resolveReady, rejectReady;
  var api = {
    ready: new Promise(function (res, rej) { resolveReady = res; rejectReady = rej; }),
    setTime: function () {}, time: function () { return 0; }, play: function () {}, pause: function () {},
    stats: function () { return { meshes: 0, triangles: 0, frames: 0, kind: "none" }; },
    samples: function () { return 0; }, live: false
  };
  mobman.viewer = api;

  function decode(b64, Type) {
    var bin = atob(b64), n = bin.length, bytes = new Uint8Array(n);
    for (var i = 0; i < n; i++) bytes[i] = bin.charCodeAt(i);
    return new Type(bytes.buffer);
  }

  function fail(root, text) {
    var p = document.createElement("p");
    p.className = "note";
    p.textContent = text;
    root.appendChild(p);
    rejectReady(new Error(text));
  }

  function start() {
    var root = document.getElementById("viewer");
    var data = document.getElementById("mobman-scene");
    if (!root || !data) return;
    var marks = { start: performance.now() };
    var scene = JSON.parse(data.textContent);
    marks.parsed = performance.now();
    var T = window.THREE, renderer, glName = "";
    try {
      // multisampling only on a GPU: software GL (SwiftShader, llvmpipe) draws 2-3 times slower with it
      renderer = new T.WebGLRenderer({ antialias: false });
      var gl = renderer.getContext(), dbg = gl.getExtension("WEBGL_debug_renderer_info");
      glName = String(gl.getParameter(dbg ? dbg.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
      if (!/swiftshader|llvmpipe|softpipe|software/i.test(glName)) {
        renderer.dispose();
        renderer = new T.WebGLRenderer({ antialias: true });
      }
    } catch (e) {
      fail(root, "The 3D view needs WebGL, which this browser does not offer (" + e.message +
                 "); the figures below still work.");
      return;
    }
    marks.context = performance.now();
    var canvasBox = root.querySelector(".viewer-canvas");
    renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    renderer.outputColorSpace = T.SRGBColorSpace;
    canvasBox.appendChild(renderer.domElement);

    var world = new T.Scene();
    world.background = new T.Color(0xeef1f5);
    var camera = new T.PerspectiveCamera(40, 16 / 9, 0.01, 500);
    camera.up.set(0, 0, 1);
    world.add(new T.HemisphereLight(0xffffff, 0x8a8f99, 1.6));
    var sun = new T.DirectionalLight(0xffffff, 1.8);
    sun.position.set(3, -4, 6);
    world.add(sun);
    var fill = new T.DirectionalLight(0xffffff, 0.6);
    fill.position.set(-4, 3, 2);
    world.add(fill);

    // ---------------------------------------------------------------- the robot
    var geoms = scene.geometries.map(function (g) {
      var geo;
      if (g.kind === "mesh") {
        geo = new T.BufferGeometry();
        geo.setAttribute("position", new T.BufferAttribute(decode(g.positions, Float32Array), 3));
        geo.setIndex(new T.BufferAttribute(decode(g.indices, Uint32Array), 1));
        if (g.normals) geo.setAttribute("normal", new T.BufferAttribute(decode(g.normals, Int8Array), 3, true));
        else geo.computeVertexNormals();
      } else if (g.kind === "box") {
        geo = new T.BoxGeometry(g.size[0], g.size[1], g.size[2]);
      } else if (g.kind === "cylinder") {       // URDF: along z; three.js: along y
        geo = new T.CylinderGeometry(g.size[0], g.size[0], g.size[1], 40);
        geo.rotateX(Math.PI / 2);
      } else {
        geo = new T.SphereGeometry(g.size[0], 32, 16);
      }
      return geo;
    });
    var materials = {};
    function material(c) {
      var key = c.join(",");
      if (!materials[key]) {
        var col = new T.Color().setRGB(c[0], c[1], c[2], T.SRGBColorSpace);
        materials[key] = new T.MeshPhongMaterial({ color: col, shininess: 30, specular: 0x222222,
          transparent: c[3] < 1, opacity: c[3] });
      }
      return materials[key];
    }
    var robot = new T.Group();
    var groups = scene.bodies.map(function (b) {
      var grp = new T.Group();
      grp.name = b.name;
      b.visuals.forEach(function (v) {
        var m = new T.Mesh(geoms[v.geometry], material(v.color));
        m.position.set(v.pose[0], v.pose[1], v.pose[2]);
        m.quaternion.set(v.pose[3], v.pose[4], v.pose[5], v.pose[6]);
        grp.add(m);
      });
      robot.add(grp);
      return grp;
    });
    world.add(robot);
    marks.built = performance.now();
    var poses = decode(scene.poses, Float32Array);
    var frameT = decode(scene.t, Float32Array);
    var nF = scene.n_frames, nB = scene.bodies.length;
    var live = scene.live || null;
    if (live) nF = 1;                    // the run's start; the streamed frames follow
    var t0 = frameT[0], t1 = live ? live.t_final : frameT[nF - 1];
    function placeAt(i) {
      for (var b = 0; b < nB; b++) {
        var p = (i * nB + b) * 7;
        groups[b].position.set(poses[p], poses[p + 1], poses[p + 2]);
        groups[b].quaternion.set(poses[p + 3], poses[p + 4], poses[p + 5], poses[p + 6]);
      }
      robot.updateMatrixWorld(true);
    }

    // ---------------------------------------------------------------- paths, ground, obstacles
    var pathT = decode(scene.path_t, Float32Array);
    function line(key, color, opts) {
      if (!scene.paths[key]) return null;
      var pts = decode(scene.paths[key], Float32Array);
      var geo = new T.BufferGeometry();
      geo.setAttribute("position", new T.BufferAttribute(pts, 3));
      // one line material (one shader program to compile: software GL compiles slowly)
      var ln = new T.Line(geo, new T.LineBasicMaterial({ color: color, transparent: true,
                                                          opacity: (opts && opts.opacity) || 1 }));
      world.add(ln);
      return ln;
    }
    line("ee_d", 0xd62728, { opacity: 0.9 });
    line("ee", 0x1f77b4, { opacity: 0.25 });
    var trail = line("ee", 0x1f77b4);
    var baseTrail = line("base", 0x2ca02c);
    var nPath = pathT.length;
    if (live) {                          // growing trails, on the streamed frames' times
      trail = growingLine(0x1f77b4);
      baseTrail = growingLine(0x2ca02c);
      pathT = new Float32Array(256);
      nPath = 0;
    }
    function growingLine(color) {
      var geo = new T.BufferGeometry();
      geo.setAttribute("position", new T.BufferAttribute(new Float32Array(3 * 256), 3));
      geo.setDrawRange(0, 0);
      var ln = new T.Line(geo, new T.LineBasicMaterial({ color: color, transparent: true, opacity: 1 }));
      ln.frustumCulled = false;
      world.add(ln);
      return ln;
    }
    function grown(a, need) {            // a typed array with room for need entries
      if (a.length >= need) return a;
      var b = new a.constructor(Math.max(need, 2 * a.length));
      b.set(a);
      return b;
    }
    placeAt(0);
    var box = new T.Box3().setFromObject(robot);
    // framed on the robot, the reference and the base path: the end effector's own trace is
    // left out, so that a run that lost its reference still opens on the robot
    ["ee_d", "base"].forEach(function (k) {
      if (scene.paths[k]) {
        var pts = decode(scene.paths[k], Float32Array);
        for (var i = 0; i + 2 < pts.length; i += 3)      // NaN where the reference prescribes nothing
          if (isFinite(pts[i] + pts[i + 1] + pts[i + 2])) box.expandByPoint(new T.Vector3(pts[i], pts[i + 1], pts[i + 2]));
      }
    });
    (scene.obstacles || []).forEach(function (o) {
      // Obstacle.to_dict(): shape, position, size (a sphere's radius as a number), rpy
      var s = o.size === undefined ? [0.2, 0.2, 0.2] : [].concat(o.size), geo, kind = o.shape || o.kind;
      if (kind === "sphere") geo = new T.SphereGeometry(s[0], 32, 16);
      else if (kind === "cylinder") { geo = new T.CylinderGeometry(s[0], s[0], s[1], 40); geo.rotateX(Math.PI / 2); }
      else geo = new T.BoxGeometry(s[0], s[1], s[2]);
      var m = new T.Mesh(geo, new T.MeshPhongMaterial({ color: 0xc0392b, transparent: true, opacity: 0.45 }));
      var p = o.position || o.xyz || [0, 0, 0], r = o.rpy || [0, 0, 0];
      m.position.set(p[0], p[1], p[2]);
      m.rotation.set(r[0], r[1], r[2], "ZYX");     // URDF's rpy: Rz(yaw) Ry(pitch) Rx(roll)
      m.updateMatrixWorld(true);
      world.add(m);
      box.expandByObject(m);
    });
    var size = box.getSize(new T.Vector3()), center = box.getCenter(new T.Vector3());
    var span = Math.max(size.x, size.y, 1.0);
    var cell = Math.pow(10, Math.floor(Math.log10(span / 4)));
    if (span / cell > 20) cell *= 5; else if (span / cell > 8) cell *= 2;
    var extent = Math.ceil((span + 4 * cell) / (2 * cell)) * 2 * cell;
    var gx = Math.round(center.x / cell) * cell, gy = Math.round(center.y / cell) * cell, half = extent / 2;
    var gridPts = [];
    for (var k = 0, nk = Math.round(extent / cell); k <= nk; k++) {
      var o = -half + k * cell;
      gridPts.push(gx + o, gy - half, 0, gx + o, gy + half, 0, gx - half, gy + o, 0, gx + half, gy + o, 0);
    }
    var gridGeo = new T.BufferGeometry();
    gridGeo.setAttribute("position", new T.Float32BufferAttribute(gridPts, 3));
    world.add(new T.LineSegments(gridGeo, new T.LineBasicMaterial({ color: 0x9aa3ae, transparent: true,
                                                                     opacity: 0.55 })));

    var radius = Math.max(size.length() / 2, 0.5);
    function homeView() {
      camera.position.set(center.x + 1.6 * radius, center.y - 2.2 * radius, center.z + 1.3 * radius);
      controls.target.copy(center);
      controls.update();
    }
    var controls = new T.OrbitControls(camera, renderer.domElement);
    controls.enableDamping = false;
    controls.screenSpacePanning = true;
    homeView();
    controls.addEventListener("change", draw);

    // ---------------------------------------------------------------- time
    var current = t0, playing = false, speed = 1, last = null, pending = false;
    var slider = root.querySelector(".viewer-time"), label = root.querySelector(".viewer-clock");
    var playBtn = root.querySelector(".viewer-play"), speedSel = root.querySelector(".viewer-speed");
    slider.min = t0; slider.max = t1; slider.step = Math.max((t1 - t0) / 2000, 1e-4); slider.value = t0;
    var qa = new T.Quaternion(), qb = new T.Quaternion();

    function samplesBefore(t) {          // path samples with time <= t
      var lo = 0, hi = nPath;
      while (lo < hi) { var mid = (lo + hi) >> 1; if (pathT[mid] <= t) lo = mid + 1; else hi = mid; }
      return Math.max(lo, 1);
    }
    function frameAt(t) {                // [i, j, a]: between frames i and j, a of the way
      if (nF < 2) return [0, 0, 0];
      if (!live) {                       // the report's frames are evenly spaced
        var f = (t - t0) / (t1 - t0) * (nF - 1), i = Math.min(Math.floor(f), nF - 1);
        return [i, Math.min(i + 1, nF - 1), f - i];
      }
      if (t >= frameT[nF - 1]) return [nF - 1, nF - 1, 0];
      var lo = 0, hi = nF - 1;           // frameT[lo] <= t < frameT[hi]
      while (hi - lo > 1) { var mid = (lo + hi) >> 1; if (frameT[mid] <= t) lo = mid; else hi = mid; }
      return [lo, hi, (t - frameT[lo]) / Math.max(frameT[hi] - frameT[lo], 1e-12)];
    }
    function apply(t) {
      current = Math.min(Math.max(t, t0), t1);
      var fa = frameAt(current), i = fa[0], j = fa[1], a = fa[2];
      for (var b = 0; b < nB; b++) {
        var p = (i * nB + b) * 7, r = (j * nB + b) * 7, g = groups[b];
        g.position.set(poses[p] + a * (poses[r] - poses[p]), poses[p + 1] + a * (poses[r + 1] - poses[p + 1]),
                       poses[p + 2] + a * (poses[r + 2] - poses[p + 2]));
        qa.set(poses[p + 3], poses[p + 4], poses[p + 5], poses[p + 6]);
        qb.set(poses[r + 3], poses[r + 4], poses[r + 5], poses[r + 6]);
        g.quaternion.copy(qa.slerp(qb, a));
      }
      var n = samplesBefore(current);
      if (trail) trail.geometry.setDrawRange(0, n);
      if (baseTrail) baseTrail.geometry.setDrawRange(0, n);
      slider.value = current;
      label.textContent = "t = " + current.toFixed(2) + " s / " + t1.toFixed(2) + " s" +
        (api.live ? " (computed: " + frameT[nF - 1].toFixed(2) + " s)" : "");
      document.dispatchEvent(new CustomEvent("mobman-time", { detail: current }));
    }
    function draw() {
      if (pending) return;
      pending = true;
      requestAnimationFrame(function () { pending = false; renderer.render(world, camera); });
    }
    function setTime(t) {
      if (typeof t !== "number" || !isFinite(t)) throw new TypeError("setTime: expected a finite number of seconds, got " + t);
      apply(t);
      renderer.render(world, camera);
    }
    function tick(now) {
      if (!playing) return;
      if (last !== null) {
        var next = current + speed * (now - last) / 1000;
        if (next >= t1) { next = t1; pause(); }
        apply(next);
        renderer.render(world, camera);
      }
      last = now;
      if (playing) requestAnimationFrame(tick);
    }
    function play() {
      if (playing) return;
      if (current >= t1) apply(t0);
      playing = true; last = null; playBtn.textContent = "Pause";
      requestAnimationFrame(tick);
    }
    function pause() { playing = false; playBtn.textContent = "Play"; }
    playBtn.addEventListener("click", function () { if (playing) pause(); else play(); });
    speedSel.addEventListener("change", function () { speed = parseFloat(speedSel.value) || 1; });
    var follow = true;                   // live: show the latest frame as it arrives
    slider.addEventListener("input", function () {
      pause();
      var v = parseFloat(slider.value);
      follow = !live || v >= frameT[nF - 1] - 0.01 * (t1 - t0);
      setTime(v);
    });
    root.querySelector(".viewer-home").addEventListener("click", homeView);

    function resize() {
      var w = canvasBox.clientWidth || 960, h = Math.round(Math.min(Math.max(w * 9 / 16, 320), 640));
      renderer.setSize(w, h);
      camera.aspect = w / h;
      camera.updateProjectionMatrix();
      draw();
    }
    window.addEventListener("resize", resize);
    function setSize(w, h) {             // a fixed size in pixels (the 3D animation's frames)
      if (!(w >= 16 && h >= 16 && w <= 8192 && h <= 8192))
        throw new RangeError("setSize: expected 16..8192 pixels, got " + w + " x " + h);
      window.removeEventListener("resize", resize);
      renderer.setPixelRatio(1);
      renderer.setSize(w, h, false);
      camera.aspect = w / h;
      camera.updateProjectionMatrix();
      renderer.render(world, camera);
    }

    function stats() {
      var meshes = 0, triangles = 0;
      robot.traverse(function (o) {
        if (o.isMesh) {
          meshes += 1;
          var g = o.geometry;
          triangles += (g.index ? g.index.count : g.attributes.position.count) / 3;
        }
      });
      return { meshes: meshes, triangles: Math.round(triangles), frames: nF, kind: scene.kind, gl: glName,
               ms: { parse: marks.parsed - marks.start, context: marks.context - marks.parsed, build: marks.built - marks.parsed,
                     draw: (marks.drawn || NaN) - marks.built, ready: marks.drawn || NaN } };
    }
    api.setTime = setTime;
    api.time = function () { return current; };
    api.play = play;
    api.pause = pause;
    api.stats = stats;
    api.setSize = setSize;
    api.samples = function () { return live ? nF : nPath; };
    if (live) {
      api.live = true;
      var source = new EventSource(live.events);
      source.addEventListener("samples", function (ev) {
        var d = JSON.parse(ev.data), n = d.n, i0 = d.i0;
        var p = decode(d.poses, Float32Array), ee = decode(d.ee, Float32Array), bs = decode(d.base, Float32Array);
        poses = grown(poses, (i0 + n) * nB * 7);
        frameT = grown(frameT, i0 + n);
        pathT = grown(pathT, i0 + n);
        poses.set(p, i0 * nB * 7);
        [[trail, ee], [baseTrail, bs]].forEach(function (lp) {
          var attr = lp[0].geometry.attributes.position, arr = grown(attr.array, 3 * (i0 + n));
          arr.set(lp[1], 3 * i0);
          if (arr !== attr.array) lp[0].geometry.setAttribute("position", new T.BufferAttribute(arr, 3));
          else attr.needsUpdate = true;
        });
        for (var k = 0; k < n; k++) { frameT[i0 + k] = d.t[k]; pathT[i0 + k] = d.t[k]; }
        nF = Math.max(nF, i0 + n);
        nPath = nF;
        if (follow && !playing) setTime(frameT[nF - 1]);
        else apply(current);
        draw();
      });
      source.addEventListener("done", function () {
        source.close();
        api.live = false;
        label.textContent = "the run ended: loading its report ...";
        location.reload();
      });
    }
    if (document.readyState === "loading")       // the figures come after the view
      document.addEventListener("DOMContentLoaded", function () { linkPlots(setTime, pause); });
    else linkPlots(setTime, pause);
    resize();
    apply(t0);
    renderer.render(world, camera);
    requestAnimationFrame(function () { marks.drawn = performance.now(); resolveReady(stats()); });
  }

  // ------------------------------------------------------------------ the 2D plots
  function linkPlots(setTime, pause) {
    var figs = document.querySelectorAll("figure[data-time-axes]");
    var cursors = [];
    figs.forEach(function (fig) {
      var axes = JSON.parse(fig.getAttribute("data-time-axes"));
      var img = fig.querySelector("img");
      if (!img || !axes.length) return;
      var wrap = document.createElement("div");
      wrap.className = "plot-wrap";
      img.parentNode.insertBefore(wrap, img);
      wrap.appendChild(img);
      axes.forEach(function (ax) {
        var c = document.createElement("div");
        c.className = "plot-cursor";
        c.style.top = (100 * ax[2]) + "%";
        c.style.height = (100 * (ax[3] - ax[2])) + "%";
        wrap.appendChild(c);
        cursors.push({ el: c, ax: ax });
      });
      function timeAt(ev) {
        var r = img.getBoundingClientRect();
        var fx = (ev.clientX - r.left) / r.width, fy = (ev.clientY - r.top) / r.height;
        for (var k = 0; k < axes.length; k++) {
          var ax = axes[k];
          if (fx >= ax[0] && fx <= ax[1] && fy >= ax[2] && fy <= ax[3])
            return ax[4] + (fx - ax[0]) / (ax[1] - ax[0]) * (ax[5] - ax[4]);
        }
        return null;
      }
      wrap.addEventListener("mousemove", function (ev) {
        var t = timeAt(ev);
        if (t !== null) { pause(); setTime(t); }
      });
    });
    document.addEventListener("mobman-time", function (ev) {
      var t = ev.detail;
      cursors.forEach(function (c) {
        var ax = c.ax, f = (t - ax[4]) / (ax[5] - ax[4]);
        c.el.style.display = f >= 0 && f <= 1 ? "block" : "none";
        c.el.style.left = (100 * (ax[0] + f * (ax[1] - ax[0]))) + "%";
      });
    });
  }

  function safeStart() {
    try { start(); } catch (e) {
      var root = document.getElementById("viewer");
      if (root) fail(root, "The 3D view could not be drawn: " + e.message);
      else rejectReady(e);
    }
  }
  safeStart();     // the script follows #viewer and the scene's JSON: both are parsed already
})();
