#!/usr/bin/python3
"""Writes a tiny convolutional network as ONNX (opset 11) for the CNN descriptor tests.

usage: make_tiny_cnn.py OUTPUT.onnx [SEED]

Input "data": 1 x 3 x 48 x 64 (N, C, H, W) float. Layers (ONNX node outputs, which OpenCV DNN
uses as layer names):
  conv1 = Conv(data, 4 filters 3x3, stride 2, pad 1)  -> 1 x 4 x 24 x 32
  relu1 = Relu(conv1)
  conv2 = Conv(relu1, 8 filters 3x3, stride 2, pad 1) -> 1 x 8 x 12 x 16
  relu2 = Relu(conv2)
  pool  = GlobalAveragePool(relu2)                     -> 1 x 8 x 1 x 1
Weights are fixed by SEED (numpy's PCG64), so the file is a real model with known content; no
download. Exit status 0 on success, 2 if the onnx module is missing (the test then skips).
"""
import sys

try:
    import numpy as np
    import onnx
    from onnx import TensorProto, helper, numpy_helper
except ImportError as e:  # pragma: no cover - depends on the machine
    sys.stderr.write("make_tiny_cnn.py: %s (install python3-onnx)\n" % e)
    sys.exit(2)


def main():
    if len(sys.argv) not in (2, 3):
        sys.stderr.write(__doc__)
        return 1
    out = sys.argv[1]
    seed = int(sys.argv[2]) if len(sys.argv) == 3 else 0
    rng = np.random.default_rng(seed)

    def weights(name, shape):
        fan_in = int(np.prod(shape[1:]))
        w = rng.normal(0.0, 1.0 / np.sqrt(fan_in), size=shape).astype(np.float32)
        return numpy_helper.from_array(w, name)

    def bias(name, n):
        return numpy_helper.from_array(rng.normal(0.0, 0.1, size=(n,)).astype(np.float32), name)

    inits = [weights("w1", (4, 3, 3, 3)), bias("b1", 4), weights("w2", (8, 4, 3, 3)), bias("b2", 8)]
    conv = dict(kernel_shape=[3, 3], strides=[2, 2], pads=[1, 1, 1, 1])
    nodes = [
        helper.make_node("Conv", ["data", "w1", "b1"], ["conv1"], name="conv1", **conv),
        helper.make_node("Relu", ["conv1"], ["relu1"], name="relu1"),
        helper.make_node("Conv", ["relu1", "w2", "b2"], ["conv2"], name="conv2", **conv),
        helper.make_node("Relu", ["conv2"], ["relu2"], name="relu2"),
        helper.make_node("GlobalAveragePool", ["relu2"], ["pool"], name="pool"),
    ]
    graph = helper.make_graph(
        nodes,
        "tiny_cnn",
        [helper.make_tensor_value_info("data", TensorProto.FLOAT, [1, 3, 48, 64])],
        [helper.make_tensor_value_info("pool", TensorProto.FLOAT, [1, 8, 1, 1])],
        initializer=inits,
    )
    model = helper.make_model(graph, producer_name="mpr-tests",
                              opset_imports=[helper.make_opsetid("", 11)])
    model.ir_version = 6  # Readable by the protobuf parser of OpenCV 4.x.
    onnx.checker.check_model(model)
    onnx.save(model, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
