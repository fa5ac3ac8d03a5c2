// A smooth rigid wall on the left side of a weightless granular backfill, pushed into it (passive).
// Backfill height h = 0.2 (the wall's height) and length 3 h, in the case's length unit. Six-node triangles
// (T6), refined along the wall. Regenerate with `make meshes`.
h = 0.2;
length = 0.6;
If (!Exists(lc_far))  // retaining-wall-coarse.geo sets its own sizes, then includes this file
  lc_far = 0.06;
  lc_wall = 0.02;
EndIf

Point(1) = {0, 0, 0, lc_wall};
Point(2) = {length, 0, 0, lc_far};
Point(3) = {length, h, 0, lc_far};
Point(4) = {0, h, 0, lc_wall};

Line(1) = {1, 2};  // the base
Line(2) = {2, 3};  // the far side
Line(3) = {3, 4};  // the surface, under the surcharge
Line(4) = {4, 1};  // the wall
Curve Loop(1) = {1, 2, 3, 4};
Plane Surface(1) = {1};

Physical Curve("bottom") = {1};
Physical Curve("right") = {2};
Physical Curve("surface") = {3};
Physical Curve("wall") = {4};
Physical Surface("backfill") = {1};

Mesh.ElementOrder = 2;
Mesh.SecondOrderLinear = 1;
Mesh.Algorithm = 6;
