// Half of a rough rigid strip footing on a weightless granular layer, symmetric about x = 0.
// Domain 0.6 x 0.4 (width x depth), footing half-width b = 0.05 on the surface at the axis, in the case's
// length unit. Six-node triangles (T6), refined under the footing: element size lc_footing there, lc_far
// at the far boundaries (footing-coarse.geo: a coarse one). Regenerate with `make meshes`.
b = 0.05;
width = 0.6;
depth = 0.4;
If (!Exists(lc_far))  // footing-coarse.geo sets its own sizes, then includes this file
  lc_far = 0.08;
  lc_footing = 0.0125;
EndIf

Point(1) = {0, 0, 0, lc_far};
Point(2) = {width, 0, 0, lc_far};
Point(3) = {width, depth, 0, lc_far};
Point(4) = {b, depth, 0, lc_footing};
Point(5) = {0, depth, 0, lc_footing};

Line(1) = {1, 2};  // the base of the layer
Line(2) = {2, 3};  // the far side
Line(3) = {3, 4};  // the free surface beside the footing, under the surcharge
Line(4) = {4, 5};  // under the footing
Line(5) = {5, 1};  // the symmetry axis
Curve Loop(1) = {1, 2, 3, 4, 5};
Plane Surface(1) = {1};

Physical Curve("bottom") = {1};
Physical Curve("right") = {2};
Physical Curve("surface") = {3};
Physical Curve("footing") = {4};
Physical Curve("axis") = {5};
Physical Surface("soil") = {1};

Mesh.ElementOrder = 2;
Mesh.SecondOrderLinear = 1;  // straight-sided triangles: mid-side nodes on the chords
Mesh.Algorithm = 6;          // Frontal-Delaunay: well-shaped triangles
