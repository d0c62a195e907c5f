"""Server side (policy side): the asynchronous policy, the speed adapter, the temporal retimer.

Nothing here imports the client side: what crosses the seam is data (rtvla.systems.messages)."""
