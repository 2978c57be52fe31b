"""The paper's algorithms as plain Python modules; nothing here imports rclpy.

Where each section of "Predictive Control for Behavior Generation of Omni-Directional
Robots" (Cunha et al.) lives:

=====================  ===============================================================
paper                  module
=====================  ===============================================================
§2   kinematics        :mod:`cambada_motion.core.kinematics`
§2.1 chord-arc         :mod:`cambada_motion.core.compensation`
§2.2 acceleration      :mod:`cambada_motion.core.limiters` (``classic_limit``)
§2.3 saturation        :mod:`cambada_motion.core.saturation`
§3   prediction        :mod:`cambada_motion.core.predictor`
§3.1 new limiter       :mod:`cambada_motion.core.limiters` (``direction_priority_limit``)
PID / rotate-first     :mod:`cambada_motion.core.controller`
one HWcomm cycle       :mod:`cambada_motion.core.hwcomm_cycle`
one agent cycle        :mod:`cambada_motion.core.agent_cycle` (and the timing model)
the robot description  :mod:`cambada_motion.core.robot` (every physical quantity, once)
the loop, virtual time :mod:`cambada_motion.core.simulation`
§4   the delay         :mod:`cambada_motion.core.delay_estimation` (from a recording)
the robot (simulated)  :mod:`cambada_motion.core.plant`
SE(2) helpers          :mod:`cambada_motion.core.geometry`
=====================  ===============================================================
"""
