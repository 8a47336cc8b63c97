"""The nominal model: platform parameters, dynamics written once, the floor."""
