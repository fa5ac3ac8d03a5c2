// The footing mesh of footing.geo, coarse: for the quick preset (100-disc REVs in a few minutes).
lc_far = 0.3;
lc_footing = 0.05;
Include "footing.geo";
