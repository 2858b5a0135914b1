"""give-drake: GIVE (Gesture Intent via Visual-Semantic Enhancement) in Drake."""
