// A 1 x 2 block of 2 x 4 eight-node quadrilaterals (Q8), the sets a drained biaxial test needs.
// Regenerate the mesh from the repository root:
//   gmsh -2 -format msh22 docs/user-guide/examples/block.geo -o docs/user-guide/examples/block.msh
// The physical groups are the names a case file's [[boundary]] tables use (fem.mesh.read: 1D groups
// become edge and node sets, 0D groups node sets); the physical surface holds the elements.

width = 1.0;
height = 2.0;
nx = 2;   // elements across
ny = 4;   // elements along the height

Point(1) = {0, 0, 0};
Point(2) = {width, 0, 0};
Point(3) = {width, height, 0};
Point(4) = {0, height, 0};

Line(1) = {1, 2};  // bottom
Line(2) = {2, 3};  // right
Line(3) = {3, 4};  // top
Line(4) = {4, 1};  // left
Curve Loop(1) = {1, 2, 3, 4};
Plane Surface(1) = {1};

// A structured grid of quadrilaterals: transfinite lines and surface, recombined (no stray triangles:
// a mesh holds one element type).
Transfinite Curve{1, 3} = nx + 1;
Transfinite Curve{2, 4} = ny + 1;
Transfinite Surface{1};
Recombine Surface{1};

// Quadratic serendipity elements (8 nodes, no centre node): the paper's Q8.
Mesh.ElementOrder = 2;
Mesh.SecondOrderIncomplete = 1;

Physical Curve("bottom") = {1};
Physical Curve("right") = {2};
Physical Curve("top") = {3};
Physical Curve("left") = {4};
Physical Point("bottom-left") = {1};
Physical Surface("specimen") = {1};
