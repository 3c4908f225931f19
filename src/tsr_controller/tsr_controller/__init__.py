"""TSR tracking law and the controller node."""
