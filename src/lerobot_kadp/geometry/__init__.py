"""Plain point geometry shared by the simulator, the policy and deployment: no LeRobot, no torch.

:mod:`.point_sampling` thins a cloud to a fixed count (one rule for every cloud the project
makes); :mod:`.depth_camera` turns depth images into base-frame points.
"""
