//! Area lights: emissive triangles gathered from the scene, sampled in
//! proportion to their power for next-event estimation.
