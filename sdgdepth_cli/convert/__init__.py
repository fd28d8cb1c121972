"""The jobs of ``sdgdepth convert`` (:mod:`~sdgdepth_cli.convert.files`: maps between disparity and
depth and between file formats, checkpoints) and ``sdgdepth export``
(:mod:`~sdgdepth_cli.convert.export`: the network as an ONNX or TorchScript file)."""
