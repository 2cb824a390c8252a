# The mechanical twin test: clone the bundled scan, then compare a packing of parents with a
# packing of clones in a DEM triaxial test on Yade (apt-get install yade):
#   shapeclone simulate examples/snow-triaxial.yaml
# With 8 packings of 1000 grains per population this takes hours on 2 cores; the --set lines in
# docs/dem.md give a quick look (e.g. --set simulate.simulator.n_grains=125 --set simulate.packings=2).
name: snow-triaxial
seed: 11
output: shapeclone-results/snow-triaxial
steps: [extract, clone, simulate, compare]

parents: {name: xrct}
descriptors: [principal_lengths, equivalent_ellipsoid, volume_surface, diameters, convexity, star_shapedness, roundness, node_radii]
sampler: {name: gaussian_copula}
embryo: {name: spherical_mesh, azimuthal_zones: 28, polar_zones: 18}
polisher: {name: laplacian}
quality_control: [{name: volume_surface, tolerance: 0.01}]
clone: {count: 300, workers: 2}

simulate:
  packings: 8                # thesis: 1 packing each; 8 give a +-1 deg 95 % interval on the peak friction angle
  workers: 2
  populations: [parents, clones]
  simulator:
    name: yade_triaxial
    n_grains: 1000           # thesis: 1000
    fidelity: clumps         # spheres | clumps | levelset | auto
    clump_spheres: 10
    mean_diameter_m: 0.001
    max_axial_strain: 0.20   # thesis: 20 %
    inertial_number: 0.001
