"""The Gymnasium shell: the env core, the registered envs, the batched vector env, the
reward, the robot family's tasks and the registration of the env ids."""
