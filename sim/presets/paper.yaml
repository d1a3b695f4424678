# A preset: one active-stereo device (docs/presets.md). render --rig preset:paper
name: paper
summary: >-
  The rig of Lim (ICRA 2009) as this project reproduces it (Rig.default): 640 x 480 cameras
  0.1 m apart, a 1024 x 768 projector between them casting SNB stripes, space-time SAD
rig:   # the keys of a rig file (docs/rig.md, "Rig files")
  image_width: 640
  image_height: 480
  K1: [[600, 0, 319.5], [0, 600, 239.5], [0, 0, 1]]
  K2: [[600, 0, 319.5], [0, 600, 239.5], [0, 0, 1]]
  baseline_m: 0.10
  projector_width: 1024
  projector_height: 768
  projector_K: [[960, 0, 511.5], [0, 960, 383.5], [0, 0, 1]]
  projector_offset: [0, 0, 0]
  ndisp: 64
  working_range_m: [1.0, 3.0]
pattern: snb
pattern_options: {}
sensor:
  exposure: 500
  ambient: 18
  electrons_per_dn: 20
  read_noise: 0.5
  bits: 8
optics:
  camera: {f_number: 4.0, focus_m: 1.5, psf_px: 0.5, sensor_mm: 3.84}
  projector: {f_number: 2.0, focus_m: 1.5, psf_px: 1.0, sensor_mm: 7.78}
engine: spacetime
sources:
  rig.image_width: "docs/paper-protocol.md: the paper's 640 x 480 cameras"
  rig.image_height: "as rig.image_width"
  rig.K1: "Rig.default: f = 600 px (assumed by this project: the paper gives no focal length)"
  rig.K2: "as rig.K1"
  rig.baseline_m: "Rig.default: 0.1 m (assumed by this project)"
  rig.projector_width: "docs/paper-protocol.md: a 1024 x 768 projector"
  rig.projector_height: "as rig.projector_width"
  rig.projector_K: "Rig.default: 1.6 x the camera focal, so one projector pixel covers 0.625 camera px"
  rig.projector_offset: "Rig.default: midway between the cameras"
  rig.ndisp: "Rig.default: 64 disparities (min Z = 0.95 m)"
  rig.working_range_m: "docs/paper-protocol.md: scenes between 1 and 3 m"
  sensor.exposure: "SensorModel default (docs/render-model.md)"
  sensor.ambient: "SensorModel default"
  sensor.electrons_per_dn: "SensorModel default"
  sensor.read_noise: "SensorModel default"
  sensor.bits: "SensorModel default"
  optics.camera.f_number: "Optics default (docs/render-model.md, 'Optics')"
  optics.camera.focus_m: "Optics default"
  optics.camera.psf_px: "Optics default"
  optics.camera.sensor_mm: "Optics default"
  optics.projector.f_number: "Optics default"
  optics.projector.focus_m: "Optics default"
  optics.projector.psf_px: "Optics default"
  optics.projector.sensor_mm: "Optics default"
