// The six virtual ADL objects of the SPINDLE paper, built from three.js
// primitives: jar with lid, ladle in a pot, pitcher, book page, cup,
// screwdriver. Each has a fixed part (in the device base frame) and a moving
// part carried by the handle (in the handle frame). Frames are the device's:
// Z up, origin at the centre of rotation O, metres. The handle grip itself
// is part of every moving part, with a stripe that makes its turn visible.
import {
  BoxGeometry, CylinderGeometry, DoubleSide, Group, LatheGeometry, Matrix4, Mesh,
  SphereGeometry, TorusGeometry, Vector2, ConeGeometry, MeshLambertMaterial,
} from 'three';
import { mergeGeometries } from 'three/addons/utils/BufferGeometryUtils.js';

// Lambert shading: cheap enough for software WebGL on a device without a GPU.
const mat = (color, extra = {}) => {
  const { roughness, metalness, ...rest } = extra;
  return new MeshLambertMaterial({ color, ...rest });
};
const M = {
  grip: mat(0x3b5bdb),
  stripe: mat(0xffffff),
  glass: mat(0xb9e3ff, { transparent: true, opacity: 0.35, roughness: 0.1, side: DoubleSide, depthWrite: false }),
  jam: mat(0xd9480f),
  lid: mat(0xe03131),
  lidTop: mat(0xfff3bf),
  steel: mat(0xadb5bd, { metalness: 0.6, roughness: 0.35, side: DoubleSide }),
  soup: mat(0xc2711d),
  wood: mat(0xa0522d),
  ceramic: mat(0xf1f3f5, { side: DoubleSide }),
  blueGlaze: mat(0x4dabf7, { side: DoubleSide }),
  water: mat(0x339af0, { transparent: true, opacity: 0.8 }),
  paper: mat(0xfffdf5, { side: DoubleSide }),
  cover: mat(0x2f9e44),
  ink: mat(0x495057),
  handleRed: mat(0xf03e3e),
  handleYellow: mat(0xfcc419),
};

// Lathe and cylinder geometry revolve about local Y; the device's axis is Z.
function upright(mesh) {
  mesh.rotation.x = Math.PI / 2;
  return mesh;
}
function at(mesh, x, y, z) {
  mesh.position.set(x, y, z);
  return mesh;
}
function cylinder(r, h, material, z0, x = 0, y = 0, segments = 40) {
  const m = upright(new Mesh(new CylinderGeometry(r, r, h, segments), material));
  return at(m, x, y, z0 + h / 2);
}
function lathe(profile, material, segments = 48) {
  return upright(new Mesh(new LatheGeometry(profile.map(([r, z]) => new Vector2(r, z)), segments), material));
}

// The grip: from z = 0.02 to 0.13 along the handle axis Z'.
function grip(material = M.grip) {
  const g = new Group();
  g.add(cylinder(0.018, 0.11, material, 0.02));
  g.add(at(new Mesh(new BoxGeometry(0.008, 0.004, 0.1), M.stripe), 0, -0.018, 0.075));
  g.add(at(new Mesh(new SphereGeometry(0.019, 24, 12), material), 0, 0, 0.13));
  return g;
}

function jar() {
  const fixed = new Group();
  fixed.add(lathe([[0, -0.14], [0.05, -0.14], [0.056, -0.13], [0.056, -0.045], [0.046, -0.028], [0.045, -0.02]], M.glass));
  fixed.add(cylinder(0.05, 0.07, M.jam, -0.135));
  const moving = new Group();
  moving.add(cylinder(0.05, 0.024, M.lid, -0.022, 0, 0, 48));
  // Ridges round the lid and a label: the turn is visible.
  for (let i = 0; i < 16; i++) {
    const a = (i / 16) * 2 * Math.PI;
    const r = at(new Mesh(new BoxGeometry(0.006, 0.006, 0.022), M.lidTop), 0.05 * Math.cos(a), 0.05 * Math.sin(a), -0.01);
    r.rotation.z = a;
    moving.add(r);
  }
  moving.add(at(new Mesh(new BoxGeometry(0.08, 0.014, 0.003), M.lidTop), 0, 0, 0.0035));
  moving.add(grip());
  return { fixed, moving };
}

function ladle() {
  const fixed = new Group();
  fixed.add(lathe([[0.0, -0.2], [0.1, -0.2], [0.104, -0.195], [0.104, -0.085], [0.11, -0.08]], M.steel, 56));
  fixed.add(cylinder(0.1, 0.004, M.soup, -0.13, 0, 0, 56));
  for (const s of [-1, 1]) fixed.add(at(new Mesh(new BoxGeometry(0.05, 0.02, 0.012), M.steel), s * 0.125, 0, -0.095));
  const moving = new Group();
  moving.add(cylinder(0.006, 0.17, M.steel, -0.15));
  const bowl = new Mesh(new SphereGeometry(0.03, 24, 12, 0, 2 * Math.PI, Math.PI / 2, Math.PI / 2), M.steel);
  upright(bowl);
  moving.add(at(bowl, 0, 0, -0.13));
  moving.add(grip(M.wood));
  return { fixed, moving };
}

function pitcher() {
  const fixed = new Group();
  // The glass it pours into, on the table to the right.
  fixed.add(at(lathe([[0, -0.2], [0.035, -0.2], [0.042, -0.1]], M.glass), 0.22, 0, 0));
  fixed.add(at(cylinder(0.034, 0.03, M.water, -0.198), 0.22, 0, 0));
  const moving = new Group();
  const body = lathe([[0, -0.1], [0.05, -0.1], [0.058, -0.06], [0.055, 0.0], [0.045, 0.04], [0.05, 0.06], [0.048, 0.062]], M.blueGlaze);
  body.position.x = 0.085;
  moving.add(body);
  const spout = new Mesh(new ConeGeometry(0.018, 0.05, 16, 1, true), M.blueGlaze);
  spout.rotation.z = -Math.PI / 2.6;
  moving.add(at(spout, 0.145, 0, 0.055));
  const handle = new Mesh(new TorusGeometry(0.045, 0.009, 12, 32, Math.PI), M.blueGlaze);
  handle.rotation.x = Math.PI / 2;
  handle.rotation.y = Math.PI / 2;
  moving.add(at(handle, 0.03, 0, -0.02));
  moving.add(grip());
  return { fixed, moving };
}

function book() {
  const fixed = new Group();
  for (const s of [-1, 1]) {
    fixed.add(at(new Mesh(new BoxGeometry(0.15, 0.21, 0.01), M.cover), s * 0.077, 0, -0.03));
    fixed.add(at(new Mesh(new BoxGeometry(0.143, 0.2, 0.01), M.paper), s * 0.075, 0, -0.02));
    for (let i = 0; i < 7; i++) {
      fixed.add(at(new Mesh(new BoxGeometry(0.11, 0.006, 0.0012), M.ink), s * 0.078, 0.075 - i * 0.025, -0.0145));
    }
  }
  const moving = new Group();
  // The page, hinged at the spine (the rotation centre's axis).
  moving.add(at(new Mesh(new BoxGeometry(0.142, 0.198, 0.0015), M.paper), 0.074, 0, -0.013));
  for (let i = 0; i < 7; i++) {
    moving.add(at(new Mesh(new BoxGeometry(0.11, 0.006, 0.0012), M.ink), 0.078, 0.075 - i * 0.025, -0.0118));
  }
  moving.add(grip());
  return { fixed, moving };
}

function cup() {
  const fixed = new Group();
  fixed.add(at(lathe([[0, -0.2], [0.05, -0.2], [0.07, -0.15]], M.ceramic), 0.2, 0, 0));
  const moving = new Group();
  moving.add(lathe([[0, -0.1], [0.036, -0.1], [0.042, -0.06], [0.045, -0.015], [0.043, -0.012]], M.ceramic));
  moving.add(cylinder(0.04, 0.004, M.water, -0.035));
  const handle = new Mesh(new TorusGeometry(0.025, 0.007, 12, 32, Math.PI), M.ceramic);
  handle.rotation.x = Math.PI / 2;
  handle.rotation.y = -Math.PI / 2;
  moving.add(at(handle, -0.045, 0, -0.055));
  moving.add(grip());
  return { fixed, moving };
}

function screwdriver() {
  const fixed = new Group();
  fixed.add(at(new Mesh(new BoxGeometry(0.18, 0.14, 0.05), M.wood), 0, 0, -0.165));
  fixed.add(cylinder(0.013, 0.004, M.steel, -0.14));
  const moving = new Group();
  moving.add(cylinder(0.0045, 0.125, M.steel, -0.105, 0, 0, 16));
  moving.add(at(new Mesh(new BoxGeometry(0.012, 0.002, 0.012), M.steel), 0, 0, -0.132));
  const g = new Group();
  g.add(cylinder(0.02, 0.11, M.handleRed, 0.02));
  for (let i = 0; i < 6; i++) {
    const a = (i / 6) * 2 * Math.PI;
    const f = at(new Mesh(new BoxGeometry(0.006, 0.006, 0.1), M.handleYellow), 0.019 * Math.cos(a), 0.019 * Math.sin(a), 0.075);
    f.rotation.z = a;
    g.add(f);
  }
  g.add(at(new Mesh(new SphereGeometry(0.021, 24, 12), M.handleRed), 0, 0, 0.13));
  moving.add(g);
  return { fixed, moving };
}

function plain() {
  return { fixed: new Group(), moving: grip() };
}

const BUILDERS = { jar, ladle, pitcher, book, cup, screwdriver };
// The ADL tasks with an object of their own (the others get the plain grip).
export const ADL_TASKS = Object.keys(BUILDERS);

// One mesh per material, the parts' placements baked into the vertices. A
// software WebGL renderer pays for every draw call (ANGLE and SwiftShader
// set each one up on the CPU): the jar was 40 meshes, its ghost as many
// again. The parts of a fixed or a moving group never move against each
// other, so nothing is lost.
export function mergeByMaterial(group) {
  group.updateMatrixWorld(true);
  const toGroup = new Matrix4().copy(group.matrixWorld).invert();
  const parts = new Map();  // material -> geometries in the group's frame
  group.traverse((o) => {
    if (!o.isMesh) return;
    const g = o.geometry.clone().applyMatrix4(new Matrix4().multiplyMatrices(toGroup, o.matrixWorld));
    if (!parts.has(o.material)) parts.set(o.material, []);
    parts.get(o.material).push(g);
  });
  const out = new Group();
  out.position.copy(group.position);
  out.quaternion.copy(group.quaternion);
  out.scale.copy(group.scale);
  for (const [material, geometries] of parts) {
    const merged = mergeGeometries(geometries, false);
    if (!merged) throw new Error('ADL object parts with different vertex attributes cannot be merged');
    for (const g of geometries) g.dispose();
    out.add(new Mesh(merged, material));
  }
  return out;
}

export function buildAdlObject(task) {
  const { fixed, moving } = (BUILDERS[task] ?? plain)();
  return { fixed: mergeByMaterial(fixed), moving: mergeByMaterial(moving) };
}

// A see-through copy of the moving part: where the handle should be.
export function ghostOf(moving) {
  const ghostMat = new MeshLambertMaterial({
    color: 0x5ce1e6, transparent: true, opacity: 0.3, depthWrite: false, emissive: 0x1b6f73,
  });
  const g = moving.clone(true);
  g.traverse((o) => {
    if (o.isMesh) o.material = ghostMat;
  });
  return mergeByMaterial(g);
}
