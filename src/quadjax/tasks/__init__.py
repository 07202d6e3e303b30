"""Learning tasks on the plant, and the one step skeleton that runs them.

Each task supplies only its own reference, start, termination, success and observation
of the reference; :func:`~quadjax.tasks.step.task_step` runs the plant and the shared
reward around them.
"""
