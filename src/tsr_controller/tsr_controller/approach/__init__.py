"""Approaches that capture on the truth plant (issue 15): guidance, control and reel law, pure Python.

  inputs.py         ApproachInputs: what the controller reads (navigation + deployer + optional line force)
  cw.py             Clohessy-Wiltshire matrices and the minimum-energy transfer of C (free-flyer guidance)
  guidance.py       tether-aware guidance: free-flyer transfer with the reel braking while the line is short
  guidance_line.py  straight-line, bow-penalised polar OCP ('straight-line'): measured, fails on the string
  laws.py           Cartesian translation law, attitude along the line, reel tension law
  controller.py     ApproachController.command(t_ns, inputs) -> u = [l_ddot0, F_Bx, F_Bz, F_M]
  harness.py        flies tsr_plant.plant_core.Plant (any variant, 'beads' for the truth) and measures
docs/approach.md explains the design and the numbers.
"""
