"""The top layer of mrdamper-gym: the ``mrdamper`` command line (:mod:`mrdamper.cli`) and the evaluation that
puts every policy side by side (:mod:`mrdamper.evaluate`, ``mrdamper evaluate``).

The packages are layered, each importing only those below it (``tests/test_layers.py`` checks it)::

    mrdamper      the command line, the evaluation harness
    agents        RL agents (Stable-Baselines3), the shipped agents
    controllers   model-based policies, the policy registry (controllers.registry)
    mr_env        the env, plants, signals, model files, the episode runner and metrics (mr_env.rollout)
"""
