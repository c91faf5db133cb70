"""Learning agents. `exojax.agents.ddpg`: pure-JAX DDPG / TD3 for any brax `Env`."""
