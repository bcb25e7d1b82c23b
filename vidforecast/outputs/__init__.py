"""What a run writes: the rendered overlay video and the JSON export.

``overlay`` turns forecasts into drawn frames (what is drawn, in which colours, and the video
loop); ``mesh`` builds and lights the skeleton mesh in numpy; ``render`` draws it offscreen with
pyrender/OSMesa; ``composite`` puts the drawing and the id labels onto the frame; ``overlap``
runs decoding and encoding beside the drawing; ``export`` writes the JSON document.
"""
