"""Optical-flow methods behind one interface, chosen by name (``vision.flow.method``)."""

from beesight.vision.config import FlowConfig
from beesight.vision.flow.base import Displacement, FlowMethod, grid_points
from beesight.vision.flow.horn_schunck import HornSchunck
from beesight.vision.flow.lucas_kanade import LucasKanade
from beesight.vision.flow.opencv_dense import Dis, Farneback

METHOD_NAMES = ("lucas_kanade", "horn_schunck", "farneback", "dis")


def make_flow_method(config: FlowConfig) -> FlowMethod:
    """The method ``config.method`` names, built from its own section."""
    if config.method == "lucas_kanade":
        return LucasKanade(config.lucas_kanade)
    if config.method == "horn_schunck":
        return HornSchunck(config.horn_schunck, config.dense_stride_px)
    if config.method == "farneback":
        return Farneback(config.farneback, config.dense_stride_px)
    return Dis(config.dis, config.dense_stride_px)


__all__ = [
    "METHOD_NAMES",
    "Dis",
    "Displacement",
    "Farneback",
    "FlowMethod",
    "HornSchunck",
    "LucasKanade",
    "grid_points",
    "make_flow_method",
]
