"""Triangle and tetrahedral meshes: capped marching cubes (STL), pymeshlab clean-up, gmsh tets
for FEA, and faceted B-reps made from STL for comparison."""
