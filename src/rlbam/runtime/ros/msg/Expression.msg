# hri_msgs/Expression: the facial expression recognised from a face
# (published on /humans/faces/<face_id>/expression, REP-155).
#
# Field layout and constants of hri_msgs/Expression from ROS4HRI's hri_msgs, ROS 1 line,
# version 0.9.0 (https://github.com/ros4hri/hri_msgs, msg/Expression.msg; string constants
# since 0.7.0, confidence since 0.5.0), BSD licence (package.xml). The fields and constants
# fix the MD5 sum and must stay exactly as they are, quotes included: ROS 1 keeps the quotes
# as part of a string constant's value, which is why rlbam strips them when it reads an
# expression. The comments are rlbam's own.
std_msgs/Header header

string NEUTRAL="neutral"
string ANGRY="angry"
string SAD="sad"
string HAPPY="happy"
string SURPRISED="surprised"
string DISGUSTED="disgusted"
string SCARED="scared"
string PLEADING="pleading"
string VULNERABLE="vulnerable"
string DESPAIRED="despaired"
string GUILTY="guilty"
string DISAPPOINTED="disappointed"
string EMBARRASSED="embarrassed"
string HORRIFIED="horrified"
string SKEPTICAL="skeptical"
string ANNOYED="annoyed"
string FURIOUS="furious"
string SUSPICIOUS="suspicious"
string REJECTED="rejected"
string BORED="bored"
string TIRED="tired"
string ASLEEP="asleep"
string CONFUSED="confused"
string AMAZED="amazed"
string EXCITED="excited"

string expression

# valence and arousal, each from -1 to +1
float32 valence
float32 arousal

# from 0 to 1
float32 confidence
