// The retaining-wall mesh of retaining-wall.geo, coarse: for the quick preset.
lc_far = 0.2;
lc_wall = 0.1;
Include "retaining-wall.geo";
