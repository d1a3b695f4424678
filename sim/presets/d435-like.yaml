# A preset: one active-stereo device (docs/presets.md). render --rig preset:d435-like
name: d435-like
summary: >-
  Intel RealSense D435 class: two global-shutter IR cameras 50 mm apart, 87 x 57 degree
  field of view at 848 x 480, a VCSEL dot projector, census SGM on the chip
rig:   # the keys of a rig file (docs/rig.md, "Rig files")
  image_width: 848
  image_height: 480
  K1: [[446.8, 0, 423.5], [0, 446.8, 239.5], [0, 0, 1]]
  K2: [[446.8, 0, 423.5], [0, 446.8, 239.5], [0, 0, 1]]
  baseline_m: 0.050
  projector_width: 1280
  projector_height: 745
  projector_K: [[686.3, 0, 639.5], [0, 686.3, 372.0], [0, 0, 1]]
  projector_offset: [0, 0, 0]
  ndisp: 128
  working_range_m: [0.3, 3.0]
pattern: dots
pattern_options:
  seed: 0
  n_dots: 13000
  dot_px: 3
  spacing_px: 5
  speckle_looks: 4
sensor:
  exposure: 400
  ambient: 4
  electrons_per_dn: 20
  read_noise: 0.7
  bits: 8
optics:
  camera: {f_number: 2.0, focus_m: 0.6, psf_px: 0.5, sensor_mm: 3.66}
  projector: {f_number: .inf, focus_m: 1.0, psf_px: 0.5, sensor_mm: 3.84}
engine: depth-camera
sources:
  rig.image_width: "Intel RealSense D400 series datasheet (337029): 848 x 480, the depth mode Intel recommends for the D435"
  rig.image_height: "as rig.image_width"
  rig.K1: "f = (848 / 2) / tan(87 deg / 2) = 446.8 px from the datasheet's depth field of view, 87 x 58 deg (H x V); principal point at the image centre (assumed)"
  rig.K2: "as rig.K1 (a rectified pair: the depth processor rectifies on the chip)"
  rig.baseline_m: "datasheet: D435 baseline 50 mm"
  rig.projector_width: "assumed: a projector image fine enough for 3-px dots"
  rig.projector_height: "745 px at the focal of projector_K gives the 57 deg vertical field of projection (Framos D435e manual: 86 x 57 deg, H x V)"
  rig.projector_K: "f = (1280 / 2) / tan(86 deg / 2) = 686.3 px from the 86 deg horizontal field of projection (Framos D435e manual, section 3.3)"
  rig.projector_offset: "assumed: midway between the cameras (the real one sits off the midpoint)"
  rig.ndisp: "datasheet / librealsense: 128 disparities at the default disparity shift 0 (min Z = f B / 127 = 0.18 m here)"
  rig.working_range_m: "datasheet: ideal range 0.3 m to 3 m"
  pattern_options.n_dots: "assumed: about one dot per 30 camera px, the density seen in D435 IR frames; not Intel's pattern"
  pattern_options.seed: "assumed: one fixed pattern per device, as a real projector casts (the render's --seed then draws only the sensor noise)"
  pattern_options.dot_px: "assumed: dots about 2 camera px across at 848 x 480"
  pattern_options.spacing_px: "assumed: Poisson-disc spacing, as a VCSEL array's emitters do not overlap"
  pattern_options.speckle_looks: "assumed: SimSense models laser speckle as a gamma field; 4 looks"
  sensor.exposure: "assumed: a 0.8-albedo wall at 1.5 m gives dots of about 140 DN, nearer walls saturate them (a fixed exposure: the real camera's auto-exposure is not modelled; pass --exposure)"
  sensor.ambient: "assumed: dim indoor infrared, 4 DN per unit albedo (the 850 nm band-pass filter keeps room light out)"
  sensor.electrons_per_dn: "assumed: 5100 e- full well over 8 bits (OmniVision OV9282 class, 3 um pixels)"
  sensor.read_noise: "assumed: 0.7 DN rms at 8 bits"
  sensor.bits: "datasheet: the depth pipeline's IR stream is 8-bit (Y8)"
  optics.camera.f_number: "datasheet: D435 depth imagers f/2.0"
  optics.camera.focus_m: "assumed: a fixed-focus lens whose circle of confusion stays under 1 px from 0.3 m to infinity"
  optics.camera.psf_px: "assumed: the project's default machine-vision lens PSF"
  optics.camera.sensor_mm: "3.66 mm gives the datasheet's 1.93 mm focal length at f = 446.8 px over 848 px"
  optics.projector.f_number: "assumed: a diffractive dot projector has no focal plane (a pinhole, sharp at every depth)"
  optics.projector.focus_m: "unused by a pinhole projector (f_number inf)"
  optics.projector.psf_px: "assumed: each emitter's spot spread over 0.5 projector px (sigma)"
  optics.projector.sensor_mm: "unused by a pinhole projector (f_number inf)"
