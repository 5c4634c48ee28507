// The console's 3D view of a cloud: the PLY file over HTTP (GET /clouds/N.ply), parsed here (binary
// little-endian or ASCII, any vertex properties, x/y/z taken), decimated to at most MAX_POINTS for the
// GPU, drawn as points with three.js (Debian's libjs-three, served at /three/): coloured by a per-point
// distance where the file has one (a property named in DISTANCE_PROPERTIES), else by height.
'use strict';

const CloudView = (() => {
  const MAX_POINTS = 2000000;
  const DISTANCE_PROPERTIES = ['distance_mm', 'distance', 'error_mm'];
  const SIZES = { char: 1, uchar: 1, int8: 1, uint8: 1, short: 2, ushort: 2, int16: 2, uint16: 2,
                  int: 4, uint: 4, int32: 4, uint32: 4, float: 4, float32: 4, double: 8, float64: 8 };
  let view = null;

  function parseHeader(bytes) {
    const text = new TextDecoder('latin1').decode(bytes.subarray(0, Math.min(bytes.length, 65536)));
    const end = text.indexOf('end_header');
    if (!text.startsWith('ply') || end < 0) throw new Error('not a PLY file');
    const headerBytes = text.indexOf('\n', end) + 1;
    const header = { format: '', vertices: 0, properties: [], headerBytes };
    let inVertex = false;
    for (const line of text.slice(0, end).split(/\r?\n/)) {
      const words = line.trim().split(/\s+/);
      if (words[0] === 'format') header.format = words[1];
      else if (words[0] === 'element') {
        inVertex = words[1] === 'vertex';
        if (inVertex) header.vertices = Number(words[2]);
      } else if (words[0] === 'property' && inVertex) {
        if (words[1] === 'list') throw new Error('list properties in the vertex element are not supported');
        header.properties.push({ type: words[1], name: words[2] });
      }
    }
    return header;
  }

  // Every `step`-th vertex's x, y, z as a Float32Array, and its distance (when the file has one).
  function readPoints(buffer, header, step) {
    const count = Math.floor((header.vertices + step - 1) / step);
    const out = new Float32Array(count * 3);
    const index = Object.fromEntries(header.properties.map((p, i) => [p.name, i]));
    const distanceName = DISTANCE_PROPERTIES.find((name) => index[name] !== undefined);
    const distances = distanceName ? new Float32Array(count) : null;
    for (const axis of ['x', 'y', 'z']) if (index[axis] === undefined) throw new Error(`the PLY has no ${axis}`);
    if (header.format === 'ascii') {
      const lines = new TextDecoder().decode(new Uint8Array(buffer, header.headerBytes)).split('\n');
      let n = 0;
      for (let v = 0; v < header.vertices && n < count; v += step, ++n) {
        const words = lines[v].trim().split(/\s+/);
        out[3 * n] = Number(words[index.x]); out[3 * n + 1] = Number(words[index.y]); out[3 * n + 2] = Number(words[index.z]);
        if (distances) distances[n] = Number(words[index[distanceName]]);
      }
      return { positions: out.subarray(0, 3 * n), distances, distanceName };
    }
    if (header.format !== 'binary_little_endian') throw new Error(`PLY format ${header.format} is not supported`);
    const offsets = [];
    let stride = 0;
    for (const property of header.properties) {
      offsets.push(stride);
      stride += SIZES[property.type] || 0;
    }
    const data = new DataView(buffer, header.headerBytes);
    const GETTERS = { char: 'getInt8', int8: 'getInt8', uchar: 'getUint8', uint8: 'getUint8', short: 'getInt16',
                      int16: 'getInt16', ushort: 'getUint16', uint16: 'getUint16', int: 'getInt32', int32: 'getInt32',
                      uint: 'getUint32', uint32: 'getUint32', float: 'getFloat32', float32: 'getFloat32',
                      double: 'getFloat64', float64: 'getFloat64' };
    const reader = (name) => {
      const getter = GETTERS[header.properties[index[name]].type];
      if (!getter) throw new Error(`PLY property type ${header.properties[index[name]].type} is not supported`);
      const offset = offsets[index[name]];
      return (base) => data[getter](base + offset, true);
    };
    const [rx, ry, rz] = [reader('x'), reader('y'), reader('z')];
    const rd = distances ? reader(distanceName) : null;
    const available = Math.min(header.vertices, Math.floor(data.byteLength / stride));
    let n = 0;
    for (let v = 0; v < available && n < count; v += step, ++n) {
      const base = v * stride;
      out[3 * n] = rx(base); out[3 * n + 1] = ry(base); out[3 * n + 2] = rz(base);
      if (rd) distances[n] = rd(base);
    }
    return { positions: out.subarray(0, 3 * n), distances, distanceName };
  }

  // Height colour map (blue → cyan → green → yellow → red), t in 0 … 1.
  function colour(t, out, i) {
    const stops = [[0.2, 0.3, 0.9], [0.1, 0.8, 0.9], [0.2, 0.8, 0.2], [0.95, 0.85, 0.1], [0.9, 0.2, 0.1]];
    const x = Math.min(Math.max(t, 0), 1) * (stops.length - 1);
    const k = Math.min(Math.floor(x), stops.length - 2);
    const f = x - k;
    for (let c = 0; c < 3; ++c) out[3 * i + c] = stops[k][c] * (1 - f) + stops[k + 1][c] * f;
  }

  function ensureView(container) {
    if (view && view.container === container) return view;
    const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    renderer.setPixelRatio(window.devicePixelRatio || 1);
    renderer.setSize(container.clientWidth, container.clientHeight);
    renderer.setClearColor(0x10131a);
    container.replaceChildren(renderer.domElement);
    const camera = new THREE.PerspectiveCamera(45, container.clientWidth / container.clientHeight, 0.1, 1e6);
    camera.up.set(0, 0, 1);  // z is up in the cell's frames
    const scene = new THREE.Scene();
    const controls = new THREE.OrbitControls(camera, renderer.domElement);
    controls.addEventListener('change', () => renderer.render(scene, camera));
    view = { container, renderer, camera, scene, controls, points: null };
    window.addEventListener('resize', () => {
      renderer.setSize(container.clientWidth, container.clientHeight);
      camera.aspect = container.clientWidth / container.clientHeight;
      camera.updateProjectionMatrix();
      renderer.render(scene, camera);
    });
    return view;
  }

  async function show(container, url) {
    if (typeof THREE === 'undefined') throw new Error('three.js did not load (/three/three.min.js: install libjs-three)');
    const response = await fetch(url);
    if (!response.ok) throw new Error(`${url}: HTTP ${response.status} ${await response.text()}`);
    const buffer = await response.arrayBuffer();
    const header = parseHeader(new Uint8Array(buffer));
    const step = Math.max(1, Math.ceil(header.vertices / MAX_POINTS));
    const { positions, distances, distanceName } = readPoints(buffer, header, step);
    const count = positions.length / 3;
    if (count === 0) throw new Error('the cloud has no points');
    let zMin = Infinity, zMax = -Infinity;
    const centre = [0, 0, 0];
    for (let i = 0; i < count; ++i) {
      const z = positions[3 * i + 2];
      if (z < zMin) zMin = z;
      if (z > zMax) zMax = z;
      for (let c = 0; c < 3; ++c) centre[c] += positions[3 * i + c] / count;
    }
    const colours = new Float32Array(count * 3);
    let colouredBy = 'height';
    if (distances) {
      // 0 (blue) … the 99th percentile of |distance| (red), so a few outliers do not wash the map out.
      const sorted = Float32Array.from(distances.subarray(0, count), Math.abs).sort();
      const top = Math.max(sorted[Math.floor(0.99 * (sorted.length - 1))], 1e-9);
      for (let i = 0; i < count; ++i) colour(Math.abs(distances[i]) / top, colours, i);
      colouredBy = `${distanceName} (red: ${top.toPrecision(2)} and more)`;
    } else {
      for (let i = 0; i < count; ++i) colour((positions[3 * i + 2] - zMin) / Math.max(zMax - zMin, 1e-9), colours, i);
    }
    const v = ensureView(container);
    if (v.points) {
      v.scene.remove(v.points);
      v.points.geometry.dispose();
    }
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.BufferAttribute(positions, 3));
    geometry.setAttribute('color', new THREE.BufferAttribute(colours, 3));
    geometry.computeBoundingSphere();
    const radius = Math.max(geometry.boundingSphere.radius, 1);
    const material = new THREE.PointsMaterial({ size: radius / 250, vertexColors: THREE.VertexColors });
    v.points = new THREE.Points(geometry, material);
    v.scene.add(v.points);
    const target = new THREE.Vector3(...centre);
    v.controls.target.copy(target);
    // From above and in front, the whole cloud in view.
    v.camera.position.set(target.x - 0.9 * radius, target.y - 1.6 * radius, target.z + 1.5 * radius);
    v.camera.near = radius / 1000;
    v.camera.far = radius * 100;
    v.camera.updateProjectionMatrix();
    v.controls.update();
    v.renderer.render(v.scene, v.camera);
    return { shown: count, total: header.vertices, zMin, zMax, colouredBy };
  }

  return { show, parseHeader, readPoints };
})();
