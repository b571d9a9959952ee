"""Train and evaluate a Faster R-CNN that knows ALFRED's object and receptacle types (``alfredfc detector``)."""
