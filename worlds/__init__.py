"""MuJoCo worlds: roads and map, the physical ego car, scripted actors, cameras, collisions."""
