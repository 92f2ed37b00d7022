"""The implicit field: surface types (F, gradient, Hessian), user equations, the level solve
(porosity -> c), the valid level ranges and the batched root solver they share."""
