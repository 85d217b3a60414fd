title: "Social value orientation: the SVO angle phi from egoistic (0) to prosocial (pi/3), PPO-CTDE"
description: >
  Each vehicle's reward mixed with its neighbours' (within scenario.svo_radius):
  r' = cos(phi) r + sin(phi) mean of the neighbours' r. The paper sweeps phi but prints no table for it.
budget: 20M
set:
  algo.name: ppo
  algo.policy: ctde
  scenario.svo: true
variants:
  phi=0: {scenario.svo_phi: 0.0}
  phi=pi/12: {scenario.svo_phi: 0.2617993877991494}
  phi=pi/6: {scenario.svo_phi: 0.5235987755982988}
  phi=pi/4: {scenario.svo_phi: 0.7853981633974483}
  phi=pi/3: {scenario.svo_phi: 1.0471975511965976}
