"""Shape checks at the network's entry points: one error type, a message that names the tensor.

A wrong shape deep inside the network surfaces as a broadcasting or convolution error far from its
cause; checking where tensors enter (the network, DP, DDC, ``DepthModel.predict``) names it instead.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch


class ShapeError(ValueError):
    """A tensor whose shape a network entry point cannot use."""


def check_shape(name: str, tensor: torch.Tensor, expected: Sequence[int | None]) -> None:
    """Raise :class:`ShapeError` unless ``tensor`` has the shape ``expected`` (``None``: any size).

    >>> check_shape("hint", torch.zeros(2, 1, 4, 4), (2, 1, None, None))
    >>> check_shape("hint", torch.zeros(2, 3, 4, 4), (2, 1, None, None))
    Traceback (most recent call last):
    ...
    sdgdepth_cli.model.shapes.ShapeError: hint must be (2, 1, *, *), got (2, 3, 4, 4)
    """
    shape = tuple(tensor.shape)
    if len(shape) != len(expected) or any(e is not None and e != s for s, e in zip(shape, expected)):
        wanted = ", ".join("*" if e is None else str(e) for e in expected)
        raise ShapeError(f"{name} must be ({wanted}{',' if len(expected) == 1 else ''}), got {shape}")


def check_stereo_inputs(left: torch.Tensor, right: torch.Tensor, hint: torch.Tensor, focal_baseline: torch.Tensor,
                        multiple: int = 1, map_name: str = "hint") -> None:
    """``left``, ``right`` ``(B, 3, H, W)``, ``hint`` ``(B, 1, H, W)`` (reported as ``map_name``),
    ``focal_baseline`` ``(B,)``, with ``H`` and ``W`` multiples of ``multiple``.

    >>> image = torch.zeros(1, 3, 8, 12)
    >>> check_stereo_inputs(image, image, torch.zeros(1, 1, 8, 12), torch.ones(1), multiple=4)
    >>> check_stereo_inputs(image, image, torch.zeros(1, 1, 8, 12), torch.ones(1), multiple=8)
    Traceback (most recent call last):
    ...
    sdgdepth_cli.model.shapes.ShapeError: left: height and width must be multiples of 8, got (1, 3, 8, 12)
    """
    check_shape("left", left, (None, 3, None, None))
    b, _, h, w = left.shape
    check_shape("right", right, (b, 3, h, w))
    check_shape(map_name, hint, (b, 1, h, w))
    check_shape("focal_baseline", focal_baseline, (b,))
    if h % multiple or w % multiple:
        raise ShapeError(f"left: height and width must be multiples of {multiple}, got {tuple(left.shape)}")
