"""Depth completion of transparent objects: FDC, ClearGrasp's global optimisation, cues, evaluation.

The pipeline is grasp.depth.pipeline.complete(rgb, raw_depth, intrinsics, cues) -> depth (metres).
"""
