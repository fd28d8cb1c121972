"""What ``infer`` can run besides the PyTorch network: the classical depth-completion methods
(:mod:`~sdgdepth_cli.methods.classical`) and files of ``sdgdepth export``
(:mod:`~sdgdepth_cli.methods.exported`), each behind the network's ``predict`` interface."""
