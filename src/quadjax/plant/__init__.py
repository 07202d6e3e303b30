"""The plant: everything between a policy and the airframe, and back.

Between the action and the airframe: the action modes (:mod:`~quadjax.plant.actions`),
the mixer, the onboard PID loops, latency, motor noise, the powertrain and battery
(:mod:`~quadjax.plant.actuators`); between the airframe and the observation: the
sensors and the estimator (:mod:`~quadjax.plant.sensors`); around it: wind and pushes
(:mod:`~quadjax.plant.surroundings`), and the domain randomisation of the vehicle
(:mod:`~quadjax.plant.randomization`). One :class:`PlantConfig`, one
:class:`PlantState`, and one plant step (:func:`~quadjax.plant.step.step`). The plant
knows no task.
"""
