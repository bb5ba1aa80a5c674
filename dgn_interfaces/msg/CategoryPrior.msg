# One entry of the External Knowledge Graph: P(category | target), dimensionless in [0, 1] (Eq. 4).
string category
float32 probability
