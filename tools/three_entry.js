// Entry of the three.js bundle that goalgrasp's HTML viewer inlines (built by
// tools/build_three_bundle.sh into goalgrasp/export/assets/vendor/three.bundle.min.js).
// Only the names the page script (goalgrasp/export/assets/viewer.js) uses, so that esbuild drops
// the rest of three (about 570 KB instead of 770 KB for the whole namespace): add a name here,
// and rebuild, when the page script needs one more.
import {
  BufferAttribute,
  BufferGeometry,
  DirectionalLight,
  DoubleSide,
  DynamicDrawUsage,
  Float32BufferAttribute,
  HemisphereLight,
  LineBasicMaterial,
  LineSegments,
  Mesh,
  MeshStandardMaterial,
  PCFShadowMap,
  PerspectiveCamera,
  PlaneGeometry,
  REVISION,
  Scene,
  ShadowMaterial,
  Vector2,
  WebGLRenderer,
} from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';

window.THREE = {
  BufferAttribute,
  BufferGeometry,
  DirectionalLight,
  DoubleSide,
  DynamicDrawUsage,
  Float32BufferAttribute,
  HemisphereLight,
  LineBasicMaterial,
  LineSegments,
  Mesh,
  MeshStandardMaterial,
  PCFShadowMap,
  PerspectiveCamera,
  PlaneGeometry,
  REVISION,
  Scene,
  ShadowMaterial,
  Vector2,
  WebGLRenderer,
};
window.OrbitControls = OrbitControls;
