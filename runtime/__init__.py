"""Actor runtime: the actor model, hosts that run actors over an injected transport, transports."""
