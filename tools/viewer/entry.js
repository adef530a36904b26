// The one bundle the report's 3D view needs: three.js and two of its add-ons (GLTFLoader,
// OrbitControls), exposed as window.VDBMOLD_THREE for the classic script vdbmold/report/viewer/viewer.js.
// Built by tools/build_viewer.sh into vdbmold/report/viewer/three-bundle.min.js; named imports so that
// esbuild leaves out what the viewer does not use.
import {
  AmbientLight, Box3, Color, DirectionalLight, DoubleSide, Group, HemisphereLight, MeshStandardMaterial,
  PerspectiveCamera, REVISION, Scene, Sphere, Vector3, WebGLRenderer,
} from 'three';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';

window.VDBMOLD_THREE = {
  AmbientLight, Box3, Color, DirectionalLight, DoubleSide, Group, HemisphereLight, MeshStandardMaterial,
  PerspectiveCamera, REVISION, Scene, Sphere, Vector3, WebGLRenderer, GLTFLoader, OrbitControls,
};
