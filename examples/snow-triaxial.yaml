# The mechanical twin test: clone the bundled scan, then compare packings of parents with packings
# of clones in a drained triaxial test on Yade (apt-get install yade):
#   nice -n 10 shapeclone run examples/snow-triaxial.yaml      # extract, clone, simulate, report
# 16 packings of 1000 grains per population: 32 Yade runs (docs/dem.md#current-figures for their cost). A quick look: --set simulate.simulator.n_grains=125 --set simulate.packings=2
name: snow-triaxial
seed: 11
output: shapeclone-results/snow-triaxial
steps: [extract, clone, simulate, compare]

# parents and clones as in examples/snow.yaml (the thesis's settings)
parents: {name: xrct, voxel_size: 1.0, length_unit: voxel, smoothing_sigma: 1.0, threshold: otsu, min_voxels: 100}
descriptors: [principal_lengths, equivalent_ellipsoid, volume_surface, diameters, convexity, star_shapedness, roundness, node_radii]
sampler: {name: gaussian_copula}
embryo: {name: spherical_mesh, azimuthal_zones: 28, polar_zones: 18}
polisher: {name: laplacian}
quality_control: [{name: volume_surface, tolerance: 0.01}, {name: diameter, tolerance: 0.02}]
clone: {count: 200, workers: 2, levelset_resolution: 45, levelset_padding: 2}

simulate:
  packings: 16               # thesis: 1 packing each; with a packing sd of ~0.8 deg, 16 give a ~+-0.5 deg 90 % interval (TOST at +-1 deg)
  workers: 2                 # two Yade runs at a time, one thread each
  populations: [parents, clones]
  simulator:
    name: yade_triaxial
    n_grains: 1000           # thesis: 1000
    fidelity: clumps         # spheres | clumps | levelset | auto
    clump_spheres: 50        # max spheres per clump (stops earlier at its coverage and RMS targets)
    mean_diameter_m: 0.001
    max_axial_strain: 0.40   # thesis: 20 %; 40 % for a critical state
    niceness: 10
