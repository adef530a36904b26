/* vdbmold's 3D view of a design (assembly.glb, or a preview made from the analysis).

   Drag to rotate, wheel to zoom, right-drag to pan; the slider explodes the parts away from the
   object, the check boxes show or hide each part. Needs three.js as window.VDBMOLD_THREE
   (three-bundle.min.js, inlined before this script) and reads the scene from the base64 text of
   <script type="application/octet-stream" id="vdbmold-glb">: it makes no network request.
   When the scene is drawn, window.vdbmoldViewer.ready is true (the report's test waits on it). */
(function () {
  'use strict';
  const T = window.VDBMOLD_THREE;
  const root = document.getElementById('viewer');
  const canvas = root.querySelector('canvas');
  const list = root.querySelector('.parts');
  const slider = root.querySelector('input.explode');
  const status = root.querySelector('.status');
  window.vdbmoldViewer = { ready: false, parts: [] };

  // colour, opacity, explode layer and shown at first, by part name (the design folder's part
  // names: docs/method.md, section "The design folder"). The metamolds start hidden: they cast
  // the silicone and are not part of the closed mold, whose place they share; their boxes show
  // them.
  const STYLE = [
    [/^object/, 0xa8a8b2, 1.0, 0, true],
    [/^silicone_1/, 0xf0903a, 0.6, 1, true],
    [/^silicone_2/, 0x4a84e0, 0.6, 1, true],
    [/^shell/, 0xd9d6cc, 0.35, 2, true],
    [/^metamold_1/, 0x52b060, 0.85, 3, false],
    [/^metamold_2/, 0xb070b8, 0.85, 3, false],
    [/^pin/, 0xf0d030, 1.0, 2, true],
    [/^parting/, 0xf2a050, 1.0, 0, true],
    [/^membranes/, 0xd8202e, 1.0, 0, true],
  ];
  function style(name) {
    for (const s of STYLE) if (s[0].test(name)) return { color: s[1], opacity: s[2], layer: s[3], shown: s[4] };
    return { color: 0x999999, opacity: 1.0, layer: 1, shown: true };
  }

  function decode(b64) {
    const bin = atob(b64.replace(/\s+/g, ''));
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return bytes.buffer;
  }

  const renderer = new T.WebGLRenderer({ canvas: canvas, antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  const scene = new T.Scene();
  scene.background = new T.Color(0xf4f4f6);
  const camera = new T.PerspectiveCamera(35, 1, 0.1, 1e5);
  scene.add(new T.HemisphereLight(0xffffff, 0x8a8a90, 1.6));
  const sun = new T.DirectionalLight(0xffffff, 1.6);
  scene.add(sun);
  const controls = new T.OrbitControls(camera, canvas);
  let parts = [];
  let centre = new T.Vector3();
  let radius = 100;
  let home = null;  // true once the scene is built

  function size() {
    const w = Math.max(root.clientWidth - 4, 200);
    const h = Math.round(Math.min(560, Math.max(320, 0.6 * w)));
    renderer.setSize(w, h, false);
    canvas.style.width = w + 'px';
    canvas.style.height = h + 'px';
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
  }

  function draw() {
    sun.position.copy(camera.position).add(new T.Vector3(0.3, 0.5, 0.8).multiplyScalar(radius));
    renderer.render(scene, camera);
  }

  function explode(t) {
    for (const p of parts) {
      p.node.position.copy(p.home).addScaledVector(p.away, t * p.layer * 0.45 * radius);
    }
    draw();
  }

  // the parts in the order a maker meets them, then any others
  const ORDER = ['object', 'silicone_1', 'silicone_2', 'shell_1', 'shell_2', 'metamold_1', 'metamold_2'];
  function rank(name) {
    const i = ORDER.findIndex(function (n) { return name.indexOf(n) === 0; });
    return i < 0 ? ORDER.length : i;
  }

  // put the camera where every visible part (as exploded now) fits the view: the parts' vertices
  // (a few thousand of them), projected on the camera's axes, give the distance each one needs
  function frame() {
    const all = new T.Box3();
    const corners = [];
    for (const p of parts) {
      if (!p.node.visible) continue;
      p.node.updateMatrixWorld(true);
      p.node.traverse(function (o) {
        if (!o.isMesh) return;
        const pos = o.geometry.attributes.position;
        const step = Math.max(1, Math.floor(pos.count / 4000));
        for (let i = 0; i < pos.count; i += step) {
          const q = new T.Vector3().fromBufferAttribute(pos, i).applyMatrix4(o.matrixWorld);
          corners.push(q);
          all.expandByPoint(q);
        }
      });
    }
    if (all.isEmpty()) return;
    const c = all.getCenter(new T.Vector3());
    const back = new T.Vector3(1.1, -1.6, 1.0).normalize();  // from the target to the camera
    const right = new T.Vector3().crossVectors(new T.Vector3(0, 0, 1), back).normalize().negate();
    const up = new T.Vector3().crossVectors(back, right).negate();
    const tanV = Math.tan(camera.fov * Math.PI / 360);
    const tanH = tanV * camera.aspect;
    let dist = 0;
    for (const q of corners) {
      const d = q.clone().sub(c);
      const z = d.dot(back);
      dist = Math.max(dist, z + Math.abs(d.dot(right)) / tanH, z + Math.abs(d.dot(up)) / tanV);
    }
    camera.position.copy(c).addScaledVector(back, 1.08 * dist);
    camera.up.set(0, 0, 1);
    camera.lookAt(c);
    controls.target.copy(c);
    controls.update();
  }

  function partsOf(gltfScene) {
    let nodes = gltfScene.children;
    while (nodes.length === 1 && !nodes[0].isMesh && nodes[0].children.length > 0) nodes = nodes[0].children;
    return nodes;
  }

  function build(gltf) {
    const all = new T.Box3();
    const nodes = partsOf(gltf.scene);
    for (const node of nodes) {
      const name = node.name || 'part';
      const s = style(name);
      const mat = new T.MeshStandardMaterial({
        color: s.color, roughness: 0.65, metalness: 0.0, side: T.DoubleSide,
        transparent: s.opacity < 1, opacity: s.opacity, depthWrite: s.opacity >= 1,
        // a piece's cavity coincides with the object's surface: draw the object in front there
        polygonOffset: s.layer > 0, polygonOffsetFactor: 2, polygonOffsetUnits: 2,
      });
      node.traverse(function (o) {
        if (o.isMesh) {
          if (!o.geometry.attributes.normal) o.geometry.computeVertexNormals();
          o.material = mat;
          o.renderOrder = s.opacity < 1 ? 1 : 0;
        }
      });
      const box = new T.Box3().setFromObject(node);
      all.union(box);
      node.visible = s.shown;
      parts.push({ name: name, node: node, layer: s.layer, box: box, home: node.position.clone(),
        away: new T.Vector3(), color: s.color });
    }
    scene.add(gltf.scene);
    const sphere = all.getBoundingSphere(new T.Sphere());
    centre = sphere.center;
    radius = Math.max(sphere.radius, 1e-3);
    const obj = parts.find(function (p) { return /^object/.test(p.name); });
    const mid = obj ? obj.box.getCenter(new T.Vector3()) : centre;
    for (const p of parts) {
      const c = p.box.getCenter(new T.Vector3()).sub(mid);
      if (c.length() > 1e-6 * radius) p.away.copy(c.normalize());
    }
    camera.near = radius / 100;
    camera.far = radius * 100;
    parts.sort(function (a, b) { return rank(a.name) - rank(b.name) || (a.name < b.name ? -1 : 1); });
    for (const p of parts) {
      const label = document.createElement('label');
      const box = document.createElement('input');
      box.type = 'checkbox';
      box.checked = p.node.visible;
      box.dataset.part = p.name;
      box.addEventListener('change', function () { p.node.visible = box.checked; draw(); });
      const swatch = document.createElement('span');
      swatch.className = 'swatch';
      swatch.style.background = '#' + p.color.toString(16).padStart(6, '0');
      label.appendChild(box);
      label.appendChild(swatch);
      label.appendChild(document.createTextNode(' ' + p.name));
      list.appendChild(label);
    }
    window.vdbmoldViewer.parts = parts.map(function (p) { return p.name; });
    size();
    explode(parseFloat(slider.value));
    frame();
    home = true;
    draw();
    status.textContent = parts.length ? '' : 'this design folder has no meshes to show';
    window.vdbmoldViewer.ready = true;
  }

  controls.addEventListener('change', draw);
  slider.addEventListener('input', function () { explode(parseFloat(slider.value)); });
  root.querySelector('button.reset').addEventListener('click', function () {
    if (!home) return;
    slider.value = slider.defaultValue;
    explode(parseFloat(slider.value));
    frame();
    draw();
  });
  window.addEventListener('resize', function () { size(); draw(); });

  size();
  try {
    const glb = decode(document.getElementById('vdbmold-glb').textContent);
    new T.GLTFLoader().parse(glb, '', build, function (err) {
      status.textContent = 'the 3D view could not read the scene: ' + err;
      console.error(err);
    });
  } catch (err) {
    status.textContent = 'the 3D view could not start: ' + err;
    console.error(err);
  }
})();
