// mobman's three.js bundle: the parts of three@0.160.1 the report's 3D view uses, and OrbitControls.
export {
  Scene, PerspectiveCamera, WebGLRenderer, Group, Mesh, Line, LineSegments, BufferGeometry, BufferAttribute,
  Float32BufferAttribute, MeshPhongMaterial, LineBasicMaterial, BoxGeometry, CylinderGeometry, SphereGeometry,
  HemisphereLight, DirectionalLight, Color, Vector3, Quaternion, Box3, SRGBColorSpace, REVISION
} from 'three';
export { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
