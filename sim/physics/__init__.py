"""The physics: the MuJoCo scene, the car, its tyres, the plant a run steps."""
