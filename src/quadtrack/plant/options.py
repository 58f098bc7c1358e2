"""The option flags the plant reads from the packed options array (``PaperOptions.pack``).

Each component declares the flags it owns next to its kernels; ``control/options.py`` packs
them and checks that no two components claim the same slot.
"""

O_B1_PRINTED = 0  # 1: the second entry of B1 as printed in eq. (2) (plant and ESO model)
O_D2_ACCEL = 7  # 1: d2 of (60) is an angular acceleration, 0: a moment
PLANT_FLAGS = (O_B1_PRINTED, O_D2_ACCEL)
