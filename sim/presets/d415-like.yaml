# A preset: one active-stereo device (docs/presets.md). render --rig preset:d415-like
name: d415-like
summary: >-
  Intel RealSense D415 class: two rolling-shutter IR cameras 55 mm apart, 65 x 40 degree
  field of view at 1280 x 720, a VCSEL dot projector, census SGM on the chip
rig:   # the keys of a rig file (docs/rig.md, "Rig files")
  image_width: 1280
  image_height: 720
  K1: [[1004.6, 0, 639.5], [0, 1004.6, 359.5], [0, 0, 1]]
  K2: [[1004.6, 0, 639.5], [0, 1004.6, 359.5], [0, 0, 1]]
  baseline_m: 0.055
  projector_width: 1280
  projector_height: 723
  projector_K: [[966.9, 0, 639.5], [0, 966.9, 361.0], [0, 0, 1]]
  projector_offset: [0, 0, 0]
  ndisp: 128
  working_range_m: [0.5, 3.0]
pattern: dots
pattern_options:
  seed: 0
  n_dots: 23000
  dot_px: 3
  spacing_px: 4
  speckle_looks: 4
sensor:
  exposure: 400
  ambient: 4
  electrons_per_dn: 12
  read_noise: 0.9
  bits: 8
optics:
  camera: {f_number: 2.0, focus_m: 0.8, psf_px: 0.5, sensor_mm: 2.40}
  projector: {f_number: .inf, focus_m: 1.0, psf_px: 0.5, sensor_mm: 3.84}
engine: depth-camera
sources:
  rig.image_width: "Intel RealSense D400 series datasheet (337029): 1280 x 720, the D415's best depth mode"
  rig.image_height: "as rig.image_width"
  rig.K1: "f = (1280 / 2) / tan(65 deg / 2) = 1004.6 px from the datasheet's depth field of view, 65 x 40 deg (H x V); principal point at the image centre (assumed)"
  rig.K2: "as rig.K1 (a rectified pair: the depth processor rectifies on the chip)"
  rig.baseline_m: "datasheet: D415 baseline 55 mm"
  rig.projector_width: "assumed: a projector image fine enough for 3-px dots"
  rig.projector_height: "723 px at the focal of projector_K gives the datasheet's 41 deg vertical field of projection"
  rig.projector_K: "f = (1280 / 2) / tan(67 deg / 2) = 966.9 px from the datasheet's 67 deg horizontal field of projection"
  rig.projector_offset: "assumed: midway between the cameras"
  rig.ndisp: "datasheet / librealsense: 128 disparities (min Z = f B / 127 = 0.44 m here; the datasheet gives 0.45 m at 1280 x 720)"
  rig.working_range_m: "datasheet: ideal range 0.5 m to 3 m"
  pattern_options.n_dots: "assumed: about one dot per 40 camera px; not Intel's pattern"
  pattern_options.seed: "assumed: one fixed pattern per device, as a real projector casts (the render's --seed then draws only the sensor noise)"
  pattern_options.dot_px: "assumed: dots about 3 camera px across at 1280 x 720"
  pattern_options.spacing_px: "assumed: Poisson-disc spacing, as a VCSEL array's emitters do not overlap"
  pattern_options.speckle_looks: "assumed: SimSense models laser speckle as a gamma field; 4 looks"
  sensor.exposure: "assumed: a 0.8-albedo wall at 1.5 m gives dots of about 140 DN, nearer walls saturate them (a fixed exposure: the real camera's auto-exposure is not modelled; pass --exposure)"
  sensor.ambient: "assumed: dim indoor infrared, 4 DN per unit albedo"
  sensor.electrons_per_dn: "assumed: smaller pixels than the D435's (OmniVision OV2740 class, 1.4 um): 3000 e- full well over 8 bits"
  sensor.read_noise: "assumed: 0.9 DN rms at 8 bits"
  sensor.bits: "datasheet: the depth pipeline's IR stream is 8-bit (Y8)"
  optics.camera.f_number: "datasheet: D415 depth imagers f/2.0"
  optics.camera.focus_m: "assumed: a fixed-focus lens focused at 0.8 m (circle of confusion about 2 px at 0.3 m, under 1 px beyond 0.6 m)"
  optics.camera.psf_px: "assumed: the project's default machine-vision lens PSF"
  optics.camera.sensor_mm: "2.40 mm gives the datasheet's 1.88 mm focal length at f = 1004.6 px over 1280 px"
  optics.projector.f_number: "assumed: a diffractive dot projector has no focal plane (a pinhole, sharp at every depth)"
  optics.projector.focus_m: "unused by a pinhole projector (f_number inf)"
  optics.projector.psf_px: "assumed: each emitter's spot spread over 0.5 projector px (sigma)"
  optics.projector.sensor_mm: "unused by a pinhole projector (f_number inf)"
