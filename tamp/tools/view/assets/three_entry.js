export {
  AmbientLight, ArrowHelper, BoxGeometry, BufferAttribute, BufferGeometry, Color, CylinderGeometry,
  DirectionalLight, DoubleSide, EdgesGeometry, Group, HemisphereLight, Line, LineBasicMaterial,
  LineSegments, Matrix4, Mesh, MeshBasicMaterial, MeshLambertMaterial, MeshStandardMaterial,
  Object3D, PerspectiveCamera, PlaneGeometry, Quaternion, Scene, SphereGeometry, SRGBColorSpace,
  Vector3, WebGLRenderer, GridHelper, Sprite, SpriteMaterial, CanvasTexture,
} from 'three';
export { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
