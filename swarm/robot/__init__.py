"""One robot process: the agent (`AgentCore` inside `Agent`) that runs the controller on what
its HAL senses and publishes its state."""
