"""EgoPose at run time (thesis ch. 4 and 7): the camera wearer's pose from head-camera flow, simulated.

One concept per module: `card` (what a model folder holds and how to feed it), `models` (its ONNX networks
and motion database), `matching` (the motion-matching reference and its controller), `estimator` (the
streaming estimate with the value fail-safe), `forecast` (3 s rollouts of a world copy), `data` (the
rendered sequences training and evaluation use). onnxruntime only; training is physpose.training.egopose.
"""
