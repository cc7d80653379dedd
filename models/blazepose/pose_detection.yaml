# BlazePose person detector (MediaPipe Pose), converted once from TFLite to ONNX: see README.md here.
card: 1
name: blazepose-detector
model: pose_detection.onnx
sha256: 34eb4cf08faaf883bb8e138f6ebc8039034409c51a69ce9bb00f59da6ee503a7
# source: mediapipe-0.10.14-cp311-cp311-manylinux_2_17_x86_64.manylinux2014_x86_64.whl
#   (sha256 a807328339e7356fda0bb14df12fedbf1d33bdf81649c5f8666b0026b1cc30b4),
#   mediapipe/modules/pose_detection/pose_detection.tflite
#   (sha256 9ba9dd3d42efaaba86b4ff0122b06f29c4122e756b329d89dca1e297fd8f866c)
# parity with the .tflite (LiteRT 2.3) over 5 inputs (3 uniform noise, the astronaut photo at two ranges):
#   max |onnx - tflite| Identity 9.6e-4 (values up to 744), Identity_1 3.4e-4 (logits up to 421)
origin: https://github.com/google-ai-edge/mediapipe (pose_detection.tflite in the mediapipe 0.10.14 wheel)
licence: Apache-2.0
input:
  name: input_1
  width: 224
  height: 224
  layout: NHWC
  channels: RGB
  mean: [127.5, 127.5, 127.5]   # MediaPipe's ImageToTensor range [-1, 1]
  std: [127.5, 127.5, 127.5]
  pad_value: 0                  # letterbox BORDER_ZERO
# outputs: Identity (1, 2254, 12) per anchor box cx, cy, w, h and keypoints (hip centre, full-body size
# point, shoulder centre, upper-body size point) as x, y, in 1/224 units relative to the anchor;
# Identity_1 (1, 2254, 1) score logits. Anchors: physpose.keypoints.blazepose.ssd_anchors.
decoder:
  type: blazepose_detector
  outputs: [Identity, Identity_1]
