# BlazePose full landmark model (MediaPipe Pose), converted once from TFLite to ONNX: see README.md here.
card: 1
name: blazepose-full
model: pose_landmark_full.onnx
sha256: 0f597b40ea353d23d0610111d6d2aa9a46dd9a00db70ff2bf46f760c5d06502c
# source: mediapipe-0.10.14-cp311-cp311-manylinux_2_17_x86_64.manylinux2014_x86_64.whl
#   (sha256 a807328339e7356fda0bb14df12fedbf1d33bdf81649c5f8666b0026b1cc30b4),
#   mediapipe/modules/pose_landmark/pose_landmark_full.tflite
#   (sha256 e9a5c5cb17f736fafd4c2ec1da3b3d331d6edbe8a0d32395855aeb2cdfd64b9f)
# parity with the .tflite (LiteRT 2.3) over 5 inputs: max |onnx - tflite| Identity 4.5e-3 (values up to
#   346 crop pixels), Identity_1 6.1e-6, Identity_3 2.8e-4, Identity_4 3.0e-5 m; Identity_2 (segmentation
#   logits up to 1.7e3, unused) 0.41
# pruned: the segmentation head (Identity_2, unused) cut out with onnx.utils.Extractor (README.md here):
#   the four kept outputs are bit-identical to the unpruned graph's; 18.3 -> 9.9 ms per pass, one thread
origin: https://github.com/google-ai-edge/mediapipe (pose_landmark_full.tflite in the mediapipe 0.10.14 wheel)
licence: Apache-2.0
input:
  name: input_1
  width: 256
  height: 256
  layout: NHWC
  channels: RGB
  mean: [0, 0, 0]               # [0, 1]
  std: [255, 255, 255]
  pad_value: 0
# outputs: Identity (1, 195) 39 points x (x, y, z in crop pixels, visibility logit, presence logit);
# Identity_1 (1, 1) pose presence (a probability); Identity_4 (1, 117) 39 world points in metres (hip
# centred); Identity_3 (1, 64, 64, 39) heatmaps (landmark refinement). The segmentation output Identity_2 is pruned.
decoder:
  type: blazepose
  outputs: [Identity, Identity_1, Identity_4, Identity_3]
  detector: pose_detection.yaml
  # the BlazePose landmark of each COCO-17 keypoint below, in order: nose 0, left/right eye 2/5,
  # left/right ear 7/8, shoulders 11/12, elbows 13/14, wrists 15/16, hips 23/24, knees 25/26, ankles 27/28
  landmarks: [0, 2, 5, 7, 8, 11, 12, 13, 14, 15, 16, 23, 24, 25, 26, 27, 28]
keypoints: coco17
